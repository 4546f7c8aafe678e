#!/usr/bin/env python
"""Mutation testing of angio-sweep with cosmic-ray: on demand, never in CI (see docs/mutation.md).

    python scripts/mutation/run.py                          # every module of the map below (~2 h on 2 cores)
    python scripts/mutation/run.py sweep/locks.py sweep/plan.py
    python scripts/mutation/run.py model/cell_kernels.py --max-mutants 40 --seed 1

What makes a run affordable:

* each module is tested only by the test files that exercise it (``TESTS``, a focused map),
  in an order that puts the fast, precise tests first, with ``pytest -x`` (a mutant dies at its first failure);
* ``NUMBA_DISABLE_JIT=1`` while a ``model/`` module is mutated: a mutated kernel would otherwise be
  recompiled for every mutant (tens of seconds); the model tests pass with the JIT off, the kernels then
  being plain Python over NumPy. The sweep modules keep the JIT (their tests run whole simulations, far
  too slow in pure Python), compiled once by the baseline run into the scratch copy's numba cache;
* the runner tests that start processes (kill -9, dask clusters, two CLI runners) are left out (``PYTEST_EXTRA``);
* an operator set that keeps one meaningful replacement per construct (``OPERATORS``), not cosmic-ray's full
  cross product (``+`` into eleven other operators, ``<`` into ``is``...), which adds mutants, not information;
* a timeout per mutant (a mutant that loops forever counts as killed, as in cosmic-ray's report);
* ``--max-mutants N``: a seeded random sample of the module's mutants, for a quick look.

Every module is mutated in a scratch copy of the tracked files (never in the work tree, which stays
untouched even when the run is killed), with ``PYTHONDONTWRITEBYTECODE=1`` (a mutant of the same size
written within the same second would otherwise be run from the previous mutant's stale ``.pyc``).

Survivors are matched against ``equivalent.toml`` (module, operator, source line, reason): equivalent
mutants are left out of the score; every other survivor is printed with its line, and the run exits 1
if any is left or a goal (``GOALS``) is missed. Reports go to ``results/mutation/<time>/`` (JSON + Markdown).
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import json
import os
import random
import resource
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
PKG = "angio_sweep"

# source module -> the tests that exercise it, fastest and most precise first
TESTS: dict[str, list[str]] = {
    "model/cell_kernels.py": [
        "tests/model/test_cell_reference.py",
        "tests/model/test_cell_terms.py",
        "tests/model/test_walls.py",
        "tests/model/test_cells.py",
    ],
    "model/cell_reference.py": ["tests/model/test_cell_reference.py"],
    "model/cells.py": [
        "tests/model/test_cell_terms.py",
        "tests/model/test_noise.py",
        "tests/model/test_walls.py",
        "tests/model/test_cell_reference.py",
        "tests/model/test_cells.py",
    ],
    "model/field_kernels.py": ["tests/model/test_field_kernels.py", "tests/model/test_cahn_hilliard.py"],
    "model/kernel_h.py": ["tests/model/test_field_kernels.py", "tests/model/test_support.py"],
    "model/pde.py": ["tests/model/test_field_kernels.py", "tests/model/test_cahn_hilliard.py"],
    "model/solvers.py": [
        "tests/model/test_field_kernels.py",
        "tests/model/test_cahn_hilliard.py",
        "tests/model/test_stability.py",
    ],
    "model/params.py": ["tests/model/test_field_kernels.py", "tests/model/test_dimensions.py"],
    "model/coupling.py": ["tests/model/test_cells.py", "tests/model/test_reductions.py"],
    "model/simulate.py": [
        "tests/model/test_cells.py",
        "tests/model/test_reductions.py",
        "tests/model/test_scenes.py",
        "tests/model/test_stability.py",
    ],
    "model/dataset.py": ["tests/model/test_reductions.py", "tests/sweep/test_storage.py"],
    "model/verification.py": ["tests/model/test_cahn_hilliard.py", "tests/model/test_convergence.py"],
    "sweep/plan.py": ["tests/sweep/test_plan.py", "tests/config/test_experiment.py"],
    "sweep/study.py": ["tests/analysis/test_studies.py"],
    "sweep/locks.py": ["tests/sweep/test_locks.py", "tests/sweep/test_runner.py"],
    "sweep/runner.py": ["tests/sweep/test_locks.py", "tests/sweep/test_runner.py"],
    "sweep/runlog.py": ["tests/sweep/test_runner.py", "tests/sweep/test_locks.py"],
    "sweep/storage.py": ["tests/sweep/test_storage.py", "tests/sweep/test_runner.py"],
}
# pytest options per module (e.g. leave out tests that only re-prove what a faster one did)
# The runner tests that start processes (kill -9 and resume, dask clusters, two CLI runners) take minutes
# each; per mutant they cost more than they add to tests/sweep/test_locks.py, which plays the other runner
# in-process. They still run in CI.
_IN_PROCESS = ["-m", "not slow", "-k", "not kill_9 and not dask and not local_workers and not two_runners"]
PYTEST_EXTRA: dict[str, list[str]] = {
    "sweep/locks.py": _IN_PROCESS,
    "sweep/runner.py": _IN_PROCESS,
    "sweep/runlog.py": _IN_PROCESS,
    "sweep/storage.py": _IN_PROCESS,
}
GOALS = {"model/": 0.95, "sweep/": 0.90}  # killed / (mutants - equivalent - incompetent)

_CMP = "core/ReplaceComparisonOperator_"
_BIN = "core/ReplaceBinaryOperator_"
OPERATORS = [
    # a comparison into its boundary neighbour and into its negation
    *(
        _CMP + p
        for p in (
            "Eq_NotEq",
            "NotEq_Eq",
            "Lt_LtE",
            "Lt_GtE",
            "LtE_Lt",
            "LtE_Gt",
            "Gt_GtE",
            "Gt_LtE",
            "GtE_Gt",
            "GtE_Lt",
            "Is_IsNot",
            "IsNot_Is",
        )
    ),
    # an arithmetic operator into its inverse (and // and % into each other)
    *(
        _BIN + p
        for p in (
            "Add_Sub",
            "Sub_Add",
            "Mul_Div",
            "Div_Mul",
            "FloorDiv_Div",
            "Mod_FloorDiv",
            "Pow_Mul",
            "BitOr_BitAnd",
            "BitAnd_BitOr",
        )
    ),
    "core/ReplaceUnaryOperator_USub_UAdd",
    "core/ReplaceUnaryOperator_Delete_Not",
    "core/AddNot",
    "core/ReplaceTrueWithFalse",
    "core/ReplaceFalseWithTrue",
    "core/ReplaceAndWithOr",
    "core/ReplaceOrWithAnd",
    "core/ReplaceBreakWithContinue",
    "core/ReplaceContinueWithBreak",
    "core/NumberReplacer",
    "core/ZeroIterationForLoop",
    "core/ExceptionReplacer",
    # left out: RemoveDecorator (with the JIT off, removing @njit is equivalent by construction),
    # VariableReplacer / VariableInserter (mostly type errors: incompetent, not informative)
]


def module_key(arg: str) -> str:
    """'sweep/locks.py', 'angio_sweep/sweep/locks.py', 'sweep.locks' -> 'sweep/locks.py'."""
    key = arg.removeprefix(f"{PKG}/").removeprefix(f"{PKG}.")
    if not key.endswith(".py"):
        key = key.replace(".", "/") + ".py"
    if key not in TESTS:
        sys.exit(f"no tests mapped for {arg!r}; known modules: {', '.join(TESTS)}")
    return key


def scratch_copy(dest: Path) -> None:
    """The tracked (and new, not ignored) files of the work tree, copied to ``dest``."""
    listed = (
        subprocess.run(
            ["git", "-C", str(ROOT), "ls-files", "-co", "--exclude-standard", "-z"], capture_output=True, check=True
        )
        .stdout.decode()
        .split("\0")
    )
    for name in filter(None, listed):
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)


def load_equivalents() -> list[dict]:
    path = HERE / "equivalent.toml"
    return tomllib.loads(path.read_text()).get("equivalent", []) if path.exists() else []


def annotation_lines(path: Path) -> set[int]:
    """Lines of the module's annotations: with ``from __future__ import annotations`` they are never
    evaluated, so a mutant there (``str | None`` into ``str & None``) is equivalent by construction."""
    tree = ast.parse(path.read_text())
    if not any(
        isinstance(n, ast.ImportFrom) and n.module == "__future__" and any(a.name == "annotations" for a in n.names)
        for n in tree.body
    ):
        return set()
    spans = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.returns is not None:
            spans.append(node.returns)
        elif isinstance(node, ast.arg) and node.annotation is not None:
            spans.append(node.annotation)
        elif isinstance(node, ast.AnnAssign):
            spans.append(node.annotation)
    return {(n.lineno, n.col_offset, n.end_lineno, n.end_col_offset) for n in spans}


def in_annotation(spec, spans: set) -> bool:
    (l0, c0), (l1, c1) = spec.start_pos, spec.end_pos
    return any((a, b) <= (l0, c0) and (l1, c1) <= (c, d) for a, b, c, d in spans)


def environ(scratch: Path, key: str) -> dict:
    """The tests' environment: the scratch copy first; the JIT off when the kernels themselves are mutated
    (elsewhere the kernels are compiled once, by the baseline run, into the scratch copy's numba cache)."""
    env = dict(
        os.environ,
        PYTHONPATH=str(scratch),
        PYTHONDONTWRITEBYTECODE="1",
        OMP_NUM_THREADS="1",
        NUMBA_NUM_THREADS="1",
        MPLBACKEND="Agg",
        PYTHONHASHSEED="0",
    )
    if key.startswith("model/"):
        env["NUMBA_DISABLE_JIT"] = "1"
    else:
        env.pop("NUMBA_DISABLE_JIT", None)
    return env


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def cosmic_ray(*args, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("cosmic-ray")
    return subprocess.run([str(exe), *args], cwd=cwd, env=env, capture_output=True, text=True)


def run_module(key: str, scratch: Path, args, equivalents: list[dict]) -> dict:
    from cosmic_ray.work_db import WorkDB, use_db

    module = f"{PKG}/{key}"
    tests = [t for t in TESTS[key] if (scratch / t).exists()]
    pytest = [
        sys.executable,
        "-m",
        "pytest",
        "-x",
        "-q",
        "-p",
        "no:cacheprovider",
        "-p",
        "no:randomly",
        "-o",
        "addopts=",
        *PYTEST_EXTRA.get(key, []),
        *tests,
    ]
    config = scratch / f"cr-{key.replace('/', '-')}.toml"
    session = config.with_suffix(".sqlite")
    config.write_text(
        "[cosmic-ray]\n"
        f"module-path = {json.dumps(module)}\n"
        f"timeout = {args.timeout}\n"
        "excluded-modules = []\n"
        f"test-command = {json.dumps(shlex.join(pytest))}\n"
        '[cosmic-ray.distributor]\nname = "local"\n'
    )
    env = environ(scratch, key)
    t0 = time.monotonic()
    baseline = None if args.count else subprocess.run(pytest, cwd=scratch, env=env, capture_output=True, text=True)
    baseline_s = time.monotonic() - t0
    if baseline is not None and baseline.returncode != 0:
        raise SystemExit(f"{module}: the unmutated tests fail; fix them first:\n{baseline.stdout[-3000:]}")
    done = cosmic_ray("init", str(config), str(session), cwd=scratch, env=env)
    if done.returncode != 0:
        raise SystemExit(f"cosmic-ray init failed for {module}:\n{done.stderr[-3000:]}")
    with use_db(str(session), WorkDB.Mode.open) as db:
        generated = db.num_work_items
        items = [w for w in db.work_items if w.mutations[0].operator_name in OPERATORS]
        spans = annotation_lines(scratch / module)
        in_annotations = sum(in_annotation(w.mutations[0], spans) for w in items)
        items = [w for w in items if not in_annotation(w.mutations[0], spans)]
        selected = len(items)
        if args.count:
            print(
                f"   {generated} generated, {selected + in_annotations} of the selected operators, "
                f"{in_annotations} in annotations (equivalent): {selected} to run",
                flush=True,
            )
            return {"module": module, "generated": generated, "selected": selected, "annotations": in_annotations}
        if args.max_mutants and len(items) > args.max_mutants:
            items = sorted(random.Random(args.seed).sample(items, args.max_mutants), key=lambda w: w.job_id)
        db.clear()
        db.add_work_items(items)
    t0, cpu0 = time.monotonic(), _children_cpu()
    done = cosmic_ray("exec", str(config), str(session), cwd=scratch, env=env)
    exec_s, cpu_s = time.monotonic() - t0, _children_cpu() - cpu0  # CPU time: what a loaded machine hides
    if done.returncode != 0:
        raise SystemExit(f"cosmic-ray exec failed for {module}:\n{done.stderr[-3000:]}")
    source = (scratch / module).read_text().splitlines()
    counts = {"killed": 0, "timeout": 0, "survived": 0, "equivalent": 0, "incompetent": 0}
    survivors, equivalent = [], []
    with use_db(str(session), WorkDB.Mode.open) as db:
        for item, result in db.completed_work_items:
            spec = item.mutations[0]
            line = spec.start_pos[0]
            text = source[line - 1].strip() if 0 < line <= len(source) else ""
            outcome = result.test_outcome.value if result.test_outcome else "incompetent"  # the worker failed
            if outcome == "killed" and result.output == "timeout":  # cosmic-ray kills the tests at the timeout
                counts["timeout"] += 1
            elif outcome == "killed":
                counts["killed"] += 1
            elif outcome == "incompetent" or result.worker_outcome.value != "normal":
                counts["incompetent"] += 1
            else:
                entry = {
                    "line": line,
                    "operator": spec.operator_name,
                    "occurrence": spec.occurrence,
                    "col": spec.start_pos[1],
                    "source": text,
                    "diff": result.diff or "",
                }
                reason = next(
                    (
                        e["reason"]
                        for e in equivalents
                        if e["module"] == module and e["operator"] == spec.operator_name and e["source"].strip() == text
                    ),
                    None,
                )
                if reason:
                    counts["equivalent"] += 1
                    equivalent.append({**entry, "reason": reason})
                else:
                    counts["survived"] += 1
                    survivors.append(entry)
    n = len(items)
    scored = n - counts["equivalent"] - counts["incompetent"]
    score = (counts["killed"] + counts["timeout"]) / scored if scored else 1.0
    return {
        "module": module,
        "tests": tests,
        "generated": generated,
        "selected": selected,
        "annotations": in_annotations,
        "run": n,
        **counts,
        "score": score,
        "baseline_s": round(baseline_s, 1),
        "exec_s": round(exec_s, 1),
        "s_per_mutant": round(exec_s / n, 2) if n else 0.0,
        "cpu_s_per_mutant": round(cpu_s / n, 2) if n else 0.0,
        "survivors": survivors,
        "equivalents": equivalent,
        "sampled": bool(args.max_mutants and generated > n),
    }


def markdown(results: list[dict]) -> str:
    lines = [
        "| module | mutants | killed | timeout | equivalent | survived | score | s/mutant | CPU s/mutant |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in results:
        lines.append(
            f"| {r['module']}{' (sample)' if r['sampled'] else ''} | {r['run']} | {r['killed']} | "
            f"{r['timeout']} | {r['equivalent']} | {r['survived']} | {r['score']:.1%} | {r['s_per_mutant']} | "
            f"{r.get('cpu_s_per_mutant', '')} |"
        )
    for r in results:
        for s in r["survivors"]:
            lines.append(f"- SURVIVED {r['module']}:{s['line']} {s['operator']} #{s['occurrence']}: `{s['source']}`")
        for s in r["equivalents"]:
            lines.append(f"- equivalent {r['module']}:{s['line']} {s['operator']}: `{s['source']}` - {s['reason']}")
    return "\n".join(lines) + "\n"


def parallel(keys: list[str], args) -> int:
    """``args.jobs`` runs of this script side by side, the modules dealt out in turn; one merged report."""
    shares = [keys[i :: args.jobs] for i in range(args.jobs)]
    passed = ["--max-mutants", str(args.max_mutants), "--seed", str(args.seed), "--timeout", str(args.timeout)]
    procs = [
        subprocess.Popen([sys.executable, __file__, *share, *passed, "--out", str(args.out / f"job{i}")])
        for i, share in enumerate(shares)
        if share
    ]
    codes = [p.wait() for p in procs]
    results = []
    for i in range(len(procs)):
        with contextlib.suppress(FileNotFoundError):
            results += json.loads((args.out / f"job{i}" / "report.json").read_text())
    (args.out / "report.json").write_text(json.dumps(results, indent=1))
    (args.out / "report.md").write_text(markdown(results))
    print(f"report: {args.out}/report.md")
    return max(codes)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("modules", nargs="*", help="modules under angio_sweep/ (default: all mapped)")
    parser.add_argument("--max-mutants", type=int, default=0, help="a seeded sample of at most N per module")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per mutant (default 300)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "mutation" / time.strftime("%Y%m%dT%H%M%S"))
    parser.add_argument("--keep", action="store_true", help="keep the scratch copy (to re-run a mutant)")
    parser.add_argument("--list", action="store_true", help="print the module -> tests map and exit")
    parser.add_argument("--count", action="store_true", help="count each module's mutants, run none")
    parser.add_argument("--jobs", type=int, default=1, help="modules mutated in parallel, each in its own copy")
    args = parser.parse_args(argv)
    if args.list:
        for key, tests in TESTS.items():
            print(f"{PKG}/{key}: {' '.join(tests)}")
        return 0
    keys = [module_key(m) for m in args.modules] or list(TESTS)
    if args.jobs > 1 and len(keys) > 1 and not args.count:
        return parallel(keys, args)
    equivalents = load_equivalents()
    scratch = Path(tempfile.mkdtemp(prefix="angio-mutation-"))
    results = []
    try:
        scratch_copy(scratch)
        args.out.mkdir(parents=True, exist_ok=True)
        for key in keys:
            print(f"== {PKG}/{key}: tests {' '.join(TESTS[key])}", flush=True)
            r = run_module(key, scratch, args, equivalents)
            results.append(r)
            if args.count:
                continue
            print(
                f"   {r['run']} mutants (of {r['selected']} selected, {r['generated']} generated), killed {r['killed']} + timeout "
                f"{r['timeout']}, equivalent {r['equivalent']}, incompetent {r['incompetent']}, SURVIVED "
                f"{r['survived']}: score {r['score']:.1%}; {r['exec_s']:.0f} s ({r['s_per_mutant']} s/mutant, {r['cpu_s_per_mutant']} CPU s/mutant; "
                f"baseline {r['baseline_s']} s)",
                flush=True,
            )
            for s in r["survivors"]:
                print(f"   SURVIVED line {s['line']} {s['operator']} #{s['occurrence']}: {s['source']}", flush=True)
            (args.out / "report.json").write_text(json.dumps(results, indent=1))
            (args.out / "report.md").write_text(markdown(results))
    finally:
        if args.keep:
            print(f"scratch copy kept: {scratch}")
        else:
            shutil.rmtree(scratch, ignore_errors=True)
    if args.count:
        print(f"total: {sum(r['selected'] for r in results)} mutants to run")
        return 0
    print(f"report: {args.out}/report.md")
    missed = [
        r["module"]
        for r in results
        if r["survived"] or r["score"] < next(g for p, g in GOALS.items() if r["module"].startswith(f"{PKG}/{p}"))
    ]
    if missed:
        print(f"goal missed or survivors left in: {', '.join(missed)}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
