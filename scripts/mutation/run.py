#!/usr/bin/env python
"""Mutation testing of angio-sweep with cosmic-ray: on demand, never in CI (see docs/mutation.md).

    python scripts/mutation/run.py --list                   # the module -> tests map (exit 1 if a module is unmapped)
    python scripts/mutation/run.py --count model/ sweep/    # mutants per module, none run
    python scripts/mutation/run.py model/ sweep/ --slice-minutes 3   # every module, 3 minutes each per pass
    python scripts/mutation/run.py sweep/locks.py --max-mutants 40 --seed 1   # a seeded sample
    python scripts/mutation/run.py model/ sweep/ --report   # the score so far, nothing run

Sessions: each module's progress is kept in ``<sessions>/<module>/`` (default
``results/mutation/sessions/<commit>/``): cosmic-ray's database (a row per mutant, its result stored
as soon as its tests end), ``meta.json`` (selection, baselines, timeouts, CPU time per mutant) and the
scratch copy the mutants are written into (rebuilt at every start: a killed run leaves its last mutant
in place). The same command again continues with the mutants that have no result, in one seeded order,
so that the mutants done at any moment are a random sample of the module's. ``--root`` mutates another
checkout (a fixed snapshot while the work tree moves on).

Timeouts: a mutant's tests are stopped after ``--timeout-factor`` (4) times the slowest baseline of the
module (the unmutated tests, timed at every start under the same load), at least ``--timeout-floor``.
A stopped mutant is a *timeout*, never a kill: at the end of the module it runs once more with
``--retry-factor`` (3) times that timeout, and what stops again stays a timeout, reported apart and
left out of the score (killed / (killed + survived)).

What makes a run affordable:

* each module is tested only by the test files that exercise it (``TESTS``, a focused map),
  in an order that puts the fast, precise tests first, with ``pytest -x`` (a mutant dies at its first failure);
* ``NUMBA_DISABLE_JIT=1`` while a ``model/`` module is mutated: a mutated kernel would otherwise be
  recompiled for every mutant (tens of seconds); the model tests pass with the JIT off, the kernels then
  being plain Python over NumPy. The other modules keep the JIT, the kernels loaded from numba's cache
  copied with the sources into the scratch copy;
* the runner tests that start processes (kill -9, dask clusters, two CLI runners) and the slow tests are
  left out (``PYTEST_EXTRA``);
* an operator set that keeps one meaningful replacement per construct (``OPERATORS``), not cosmic-ray's full
  cross product (``+`` into eleven other operators, ``<`` into ``is``...), which adds mutants, not information.

Every module is mutated in its scratch copy (never in the tree, which stays untouched even when the run
is killed), with ``PYTHONDONTWRITEBYTECODE=1`` (a mutant of the same size written within the same second
would otherwise be run from the previous mutant's stale ``.pyc``).

Survivors are matched against ``equivalent.toml`` (module, operator, source line, reason): equivalent
mutants are left out of the score; every other survivor is printed with its line, and the run exits 1
if any survivor or timeout is left or a goal (``GOALS``) is missed. ``report.md`` and ``report.json`` go
to the sessions folder after every module.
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
import signal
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
_KERNELS = ["tests/model/test_field_kernels.py", "tests/model/test_multigrid.py"]
_CH = ["tests/model/test_cahn_hilliard.py", "tests/model/test_convergence.py"]
_STORAGE = ["tests/sweep/test_storage.py", "tests/sweep/test_integrity.py", "tests/sweep/test_index.py"]
_RUNNER = ["tests/sweep/test_locks.py", "tests/sweep/test_lock_faults.py", "tests/sweep/test_runner.py"]
TESTS: dict[str, list[str]] = {
    # model/: the numerics (mutated with the JIT off, see environ)
    "model/stencil.py": ["tests/model/test_known_stencils.py", *_KERNELS],
    "model/bilaplacian.py": ["tests/model/test_known_stencils.py", *_KERNELS, "tests/model/test_cahn_hilliard.py"],
    "model/implicit_system.py": _KERNELS,
    "model/cg.py": _KERNELS,
    "model/vcycle.py": ["tests/model/test_multigrid.py", "tests/model/test_field_kernels.py"],
    "model/multigrid.py": ["tests/model/test_multigrid.py", "tests/model/test_field_kernels.py"],
    "model/field_kernels.py": [*_KERNELS, "tests/model/test_cahn_hilliard.py"],
    "model/kernel_h.py": ["tests/model/test_field_kernels.py", "tests/model/test_support.py"],
    "model/compiled.py": _KERNELS,
    "model/compile_watch.py": ["tests/sweep/test_progress.py"],
    "model/settings.py": [
        "tests/model/test_known_stencils.py",
        *_KERNELS,
        "tests/model/test_stability.py",
        "tests/model/test_convergence.py",
    ],
    "model/pde.py": ["tests/model/test_field_kernels.py", *_CH],
    "model/solvers.py": [*_KERNELS, "tests/model/test_cahn_hilliard.py", "tests/model/test_stability.py"],
    "model/params.py": [
        "tests/model/test_field_kernels.py",
        "tests/model/test_dimensions.py",
        "tests/model/test_convergence.py",
    ],
    "model/verification.py": _CH,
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
    "model/coupling.py": [
        "tests/model/test_stability.py",
        "tests/model/test_cells.py",
        "tests/model/test_reductions.py",
    ],
    # sweep/: the machinery (JIT on, compiled once per module by the baseline run)
    "sweep/atomic.py": ["tests/sweep/test_atomic.py", "tests/sweep/test_storage.py", "tests/sweep/test_integrity.py"],
    "sweep/runfile.py": _STORAGE,
    "sweep/folder.py": [*_STORAGE, "tests/sweep/test_manifest_check.py"],
    "sweep/index.py": ["tests/sweep/test_index.py", "tests/sweep/test_runner.py"],
    "sweep/manifest_check.py": ["tests/sweep/test_manifest_check.py"],
    "sweep/status.py": ["tests/sweep/test_index.py", "tests/sweep/test_integrity.py"],
    "sweep/locks.py": _RUNNER,
    "sweep/options.py": [
        "tests/sweep/test_options.py",
        "tests/sweep/test_lock_faults.py",
        "tests/sweep/test_runner.py",
    ],
    "sweep/triage.py": ["tests/sweep/test_integrity.py", "tests/sweep/test_index.py", "tests/sweep/test_runner.py"],
    "sweep/runner.py": _RUNNER,
    "sweep/runlog.py": ["tests/sweep/test_runner.py", "tests/sweep/test_locks.py"],
    "sweep/compute.py": ["tests/sweep/test_runner.py", "tests/sweep/test_storage.py", "tests/sweep/test_progress.py"],
    "sweep/backends.py": ["tests/sweep/test_runner.py", "tests/sweep/test_lock_faults.py"],
    "sweep/progress.py": ["tests/sweep/test_progress.py", "tests/sweep/test_estimate.py"],
    "sweep/estimate.py": ["tests/sweep/test_estimate_known.py", "tests/sweep/test_estimate.py"],
    "sweep/plan.py": ["tests/sweep/test_plan.py", "tests/config/test_experiment.py"],
    "sweep/designs.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_sensitivity.py"],
    "sweep/experiment.py": [
        "tests/sweep/test_plan.py",
        "tests/config/test_experiment.py",
        "tests/cli/test_input_faults.py",
    ],
    "sweep/measurable.py": ["tests/cli/test_input_faults.py", "tests/analysis/test_sensitivity.py"],
    "sweep/explore.py": ["tests/analysis/test_sensitivity.py", "tests/cli/test_input_faults.py"],
    "sweep/provenance.py": ["tests/config/test_experiment.py", "tests/sweep/test_runner.py"],
    "sweep/study.py": ["tests/analysis/test_studies.py"],
    # simulation/: one run from a configuration
    "simulation/inputs.py": ["tests/model/test_cell_terms.py", "tests/model/test_cells.py"],
    "simulation/simulate.py": [
        "tests/model/test_cells.py",
        "tests/model/test_reductions.py",
        "tests/model/test_scenes.py",
        "tests/model/test_stability.py",
    ],
    "simulation/dataset.py": ["tests/model/test_reductions.py", "tests/sweep/test_storage.py"],
    "simulation/pypde_trackers.py": ["tests/model/test_pypde_trackers.py"],
    # analysis/: what is computed from the runs
    "analysis/workprecision/orders.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_studies.py"],
    "analysis/workprecision/build.py": ["tests/analysis/test_studies.py"],
    "analysis/workprecision/table.py": ["tests/analysis/test_studies.py"],
    "analysis/workprecision/suggest.py": ["tests/analysis/test_studies.py"],
    "analysis/workprecision/__init__.py": ["tests/analysis/test_studies.py"],
    "analysis/errors.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_studies.py"],
    "analysis/stability.py": ["tests/analysis/test_studies.py"],
    "analysis/study_tables.py": ["tests/analysis/test_studies.py"],
    "analysis/labels.py": ["tests/analysis/test_studies.py"],
    "analysis/sensitivity.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_sensitivity.py"],
    "analysis/metrics.py": [
        "tests/analysis/test_known_values.py",
        "tests/analysis/test_metrics.py",
        "tests/analysis/test_ensemble.py",
    ],
    "analysis/skeleton.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_metrics.py"],
    "analysis/ensemble.py": ["tests/analysis/test_ensemble.py"],
    "analysis/scalars.py": ["tests/analysis/test_metrics.py", "tests/cli/test_input_faults.py"],
    "analysis/claims.py": ["tests/analysis/test_claims.py"],
}
# the compile-time helpers only make sense compiled
JIT_ON = {"model/compiled.py", "model/compile_watch.py"}
# pytest options per module (e.g. leave out tests that only re-prove what a faster one did)
# The runner tests that start processes (kill -9 and resume, dask clusters, two CLI runners) take minutes
# each; per mutant they cost more than they add to tests/sweep/test_locks.py, which plays the other runner
# in-process. They still run in CI.
_IN_PROCESS = ["-m", "not slow", "-k", "not kill_9 and not dask and not local_workers and not two_runners"]
PYTEST_EXTRA: dict[str, list[str]] = {
    key: _IN_PROCESS for key in TESTS if key.startswith("sweep/") or key.startswith("simulation/")
}
PYTEST_EXTRA.update({key: ["-m", "not slow"] for key in TESTS if key.startswith("analysis/")})
GOALS = {
    "model/": 0.95,
    "sweep/": 0.90,
    "simulation/": 0.90,
    "analysis/": 0.90,
}  # killed / (mutants - equivalent - incompetent)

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


def expand(args: list[str]) -> list[str]:
    """Module arguments, where a folder ('model/', 'sweep') stands for its mapped modules in map order."""
    keys: list[str] = []
    for arg in args:
        folder = arg.removeprefix(f"{PKG}/").rstrip("/") + "/"
        inside = [k for k in TESTS if k.startswith(folder)]
        keys += inside if inside and not arg.endswith(".py") else [module_key(arg)]
    return list(dict.fromkeys(keys))


def unmapped(root: Path) -> list[str]:
    """Modules of the mapped packages that the map misses (a restructure adds or renames them); an
    ``__init__.py`` counts only when it defines something."""
    folders = {k.split("/")[0] for k in TESTS}
    found = {str(p.relative_to(root / PKG)) for f in folders for p in (root / PKG / f).rglob("*.py")}
    return sorted(
        k for k in found - set(TESTS) if not k.endswith("__init__.py") or "def " in (root / PKG / k).read_text()
    )


def tree_commit(root: Path) -> str:
    """The commit of the tree to mutate, '+dirty' when its package or tests differ from it."""
    git = ["git", "-C", str(root)]
    commit = subprocess.run([*git, "rev-parse", "--short=7", "HEAD"], capture_output=True, text=True, check=True)
    dirty = subprocess.run([*git, "status", "--porcelain", "--", PKG, "tests"], capture_output=True, text=True).stdout
    return commit.stdout.strip() + ("+dirty" if dirty.strip() else "")


def scratch_copy(root: Path, dest: Path) -> None:
    """The tracked (and new, not ignored) files of ``root``, copied to ``dest`` (emptied first: a killed
    run leaves its last mutant in place)."""
    shutil.rmtree(dest, ignore_errors=True)
    listed = (
        subprocess.run(
            ["git", "-C", str(root), "ls-files", "-co", "--exclude-standard", "-z"], capture_output=True, check=True
        )
        .stdout.decode()
        .split("\0")
    )
    for name in filter(None, listed):
        src = root / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    # numba's cache of the kernels, beside their sources (copied with their times, so numba takes it): a
    # baseline with the JIT on then loads the kernels instead of compiling them (minutes of CPU)
    for cached in (root / PKG).rglob("__pycache__/*.nb[ic]"):
        target = dest / cached.relative_to(root)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(cached, target)


def load_equivalents() -> list[dict]:
    path = HERE / "equivalent.toml"
    return tomllib.loads(path.read_text()).get("equivalent", []) if path.exists() else []


def annotation_lines(path: Path) -> set[tuple[int, int, int, int]]:
    """Spans of the module's annotations: with ``from __future__ import annotations`` they are never
    evaluated, so a mutant there (``str | None`` into ``str & None``) is equivalent by construction."""
    tree = ast.parse(path.read_text())
    if not any(
        isinstance(n, ast.ImportFrom) and n.module == "__future__" and any(a.name == "annotations" for a in n.names)
        for n in tree.body
    ):
        return set()
    spans: list[ast.expr] = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.returns is not None:
            spans.append(node.returns)
        elif isinstance(node, ast.arg) and node.annotation is not None:
            spans.append(node.annotation)
        elif isinstance(node, ast.AnnAssign):
            spans.append(node.annotation)
    return {(n.lineno, n.col_offset, n.end_lineno or n.lineno, n.end_col_offset or 0) for n in spans}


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
    if key.startswith("model/") and key not in JIT_ON:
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


def pytest_command(key: str, tests: list[str]) -> list[str]:
    return [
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


def write_config(path: Path, module: str, timeout: float, pytest: list[str]) -> None:
    path.write_text(
        "[cosmic-ray]\n"
        f"module-path = {json.dumps(module)}\n"
        f"timeout = {timeout:.0f}\n"
        "excluded-modules = []\n"
        f"test-command = {json.dumps(shlex.join(pytest))}\n"
        '[cosmic-ray.distributor]\nname = "local"\n'
    )


class Session:
    """One module's mutation session, kept in ``<sessions>/<module>/``: cosmic-ray's database (``session.sqlite``,
    one row per mutant and its result, written as each mutant finishes), ``meta.json`` (the selection, the
    baselines, the timeouts, the CPU time spent) and the scratch copy the mutants are written into (rebuilt
    at every start). Running the same command again continues with the mutants that have no result."""

    def __init__(self, sessions: Path, key: str):
        self.key = key
        self.module = f"{PKG}/{key}"
        self.dir = sessions / key.replace("/", "-").removesuffix(".py")
        self.db = self.dir / "session.sqlite"
        self.meta_path = self.dir / "meta.json"
        self.scratch = self.dir / "scratch"
        self.meta: dict = json.loads(self.meta_path.read_text()) if self.meta_path.exists() else {}

    @property
    def started(self) -> bool:
        return self.db.exists() and bool(self.meta.get("selected_ids"))

    def save(self) -> None:
        tmp = self.meta_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.meta, indent=1))
        tmp.replace(self.meta_path)  # a kill between the two leaves the previous meta, never half of one


def select(session: Session, config: Path, env: dict, args) -> None:
    """``cosmic-ray init``, then the operators and the sample kept (once per session)."""
    from cosmic_ray.work_db import WorkDB, use_db

    session.db.unlink(missing_ok=True)
    done = cosmic_ray("init", str(config), str(session.db), cwd=session.scratch, env=env)
    if done.returncode != 0:
        raise SystemExit(f"cosmic-ray init failed for {session.module}:\n{done.stderr[-3000:]}")
    with use_db(str(session.db), WorkDB.Mode.open) as db:
        generated = db.num_work_items
        items = [w for w in db.work_items if w.mutations[0].operator_name in OPERATORS]
        spans = annotation_lines(session.scratch / session.module)
        in_annotations = sum(in_annotation(w.mutations[0], spans) for w in items)
        items = [w for w in items if not in_annotation(w.mutations[0], spans)]
        selected = len(items)
        if args.max_mutants and len(items) > args.max_mutants:
            items = sorted(random.Random(args.seed).sample(items, args.max_mutants), key=lambda w: w.job_id)
        db.clear()
        db.add_work_items(items)
    session.meta.update(
        module=session.module,
        generated=generated,
        selected=selected,
        annotations=in_annotations,
        max_mutants=args.max_mutants,
        seed=args.seed,
        selected_ids=[w.job_id for w in items],
        cpu_s=0.0,
        wall_s=0.0,
    )


def timeouts_of(db) -> list[str]:
    """Job ids whose tests were stopped by the timeout (cosmic-ray records these as killed, output 'timeout')."""
    return [i.job_id for i, r in db.completed_work_items if r.output == "timeout"]


def forget(db, job_ids: list[str]) -> None:
    """Drop these results, so that ``cosmic-ray exec`` runs the mutants again (WorkDB has no public call)."""
    from cosmic_ray.work_db import WorkResultStorage

    with db._session_maker.begin() as s:  # noqa: SLF001
        s.query(WorkResultStorage).filter(WorkResultStorage.job_id.in_(job_ids)).delete(synchronize_session=False)


def execute(
    session: Session, env: dict, pytest: list[str], timeout: float, job_ids: list[str], deadline: float
) -> None:
    """Run these mutants in turn (as cosmic-ray's local distributor does), each result stored as it comes,
    until ``deadline`` (``time.monotonic()``; 0: none)."""
    from cosmic_ray.mutating import mutate_and_test
    from cosmic_ray.work_db import WorkDB, use_db

    saved_env, saved_cwd = dict(os.environ), os.getcwd()
    os.environ.clear()
    os.environ.update(env)  # cosmic-ray passes its own environment on to the tests
    os.chdir(session.scratch)
    durations = session.meta.setdefault("durations", {})
    try:
        with use_db(str(session.db), WorkDB.Mode.open) as db:
            items = {w.job_id: w for w in db.work_items}
            for job_id in job_ids:
                if deadline and time.monotonic() > deadline:
                    break
                t0, cpu0 = time.monotonic(), _children_cpu()
                result = mutate_and_test(items[job_id].mutations, shlex.join(pytest), timeout)
                db.set_result(job_id, result)
                wall, cpu = time.monotonic() - t0, _children_cpu() - cpu0  # CPU time: what a loaded machine hides
                durations[job_id] = [round(wall, 1), round(cpu, 1), round(timeout)]
                session.meta["wall_s"] += wall
                session.meta["cpu_s"] += cpu
                session.save()
    finally:
        os.chdir(saved_cwd)
        os.environ.clear()
        os.environ.update(saved_env)


def pending_ids(session: Session, seed: int) -> list[str]:
    """The mutants without a result, in one seeded order that every resumption follows: the mutants done
    at any moment are a random sample of the module's, so a partial score estimates the whole one."""
    from cosmic_ray.work_db import WorkDB, use_db

    with use_db(str(session.db), WorkDB.Mode.open) as db:
        done = {job_id for job_id, _ in db.results}
    order = sorted(session.meta["selected_ids"])
    random.Random(seed).shuffle(order)
    return [j for j in order if j not in done]


def prepare(key: str, root: Path, args) -> tuple[Session, dict, list[str]]:
    """A fresh scratch copy, the baseline (the unmutated tests, timed) and, the first time, the selection."""
    session = Session(args.sessions, key)
    session.dir.mkdir(parents=True, exist_ok=True)
    scratch_copy(root, session.scratch)
    tests = [t for t in TESTS[key] if (session.scratch / t).exists()]
    pytest = pytest_command(key, tests)
    env = environ(session.scratch, key)
    sample = {"max_mutants": args.max_mutants, "seed": args.seed}
    if session.started and any(session.meta.get(k) != v for k, v in sample.items()):
        raise SystemExit(f"{session.dir} holds another sample ({sample}); give another --sessions folder")
    t0 = time.monotonic()
    baseline = subprocess.run(pytest, cwd=session.scratch, env=env, capture_output=True, text=True)
    baseline_s = time.monotonic() - t0
    if baseline.returncode != 0:
        raise SystemExit(f"{session.module}: the unmutated tests fail; fix them first:\n{baseline.stdout[-3000:]}")
    if not session.started:
        config = session.dir / "cosmic-ray.toml"
        write_config(config, session.module, 60.0, pytest)
        select(session, config, env, args)
    session.meta.setdefault("baselines_s", []).append(round(baseline_s, 1))
    session.meta["tests"] = tests
    session.meta["command"] = shlex.join(pytest)
    session.save()
    return session, env, pytest


def run_module(key: str, root: Path, args, prepared: dict) -> bool:
    """Run the module's pending mutants until ``deadline``, then (once) its timeouts with a longer timeout: a
    mutant stopped by the timeout again stays a 'timeout', never a kill. True when nothing is left to run."""
    from cosmic_ray.work_db import WorkDB, use_db

    if key not in prepared:
        prepared[key] = prepare(key, root, args)
    session, env, pytest = prepared[key]
    deadline = time.monotonic() + 60 * args.slice_minutes if args.slice_minutes else 0.0  # the baseline apart
    # the slowest baseline seen: a mutant's tests under the same load take about as long, -x stops them earlier
    timeout = max(args.timeout_floor, args.timeout_factor * max(session.meta["baselines_s"]))
    session.meta["timeout_s"] = round(timeout)
    pending = pending_ids(session, args.seed)
    total = len(session.meta["selected_ids"])
    print(
        f"   baseline {session.meta['baselines_s'][-1]:.0f} s, timeout {timeout:.0f} s; {len(pending)} of {total} to run",
        flush=True,
    )
    execute(session, env, pytest, timeout, pending, deadline)
    if pending_ids(session, args.seed):
        return False
    with use_db(str(session.db), WorkDB.Mode.open) as db:
        retried = set(session.meta.setdefault("retried", []))
        again = [j for j in timeouts_of(db) if j not in retried]
        if again and args.retry_factor > 1:
            print(
                f"   {len(again)} timeout(s): once more with a timeout of {args.retry_factor * timeout:.0f} s",
                flush=True,
            )
            forget(db, again)
    if again and args.retry_factor > 1:
        session.meta["retried"] += again
        session.meta["retry_timeout_s"] = round(args.retry_factor * timeout)
        session.save()
        execute(session, env, pytest, args.retry_factor * timeout, again, 0.0)
    return True


def classify(item, result, source: list[str], module: str, equivalents: list[dict]) -> tuple[str, dict]:
    spec = item.mutations[0]
    line = spec.start_pos[0]
    text = source[line - 1].strip() if 0 < line <= len(source) else ""
    entry = {
        "line": line,
        "operator": spec.operator_name,
        "occurrence": spec.occurrence,
        "col": spec.start_pos[1],
        "source": text,
        "diff": result.diff or "",
        "job_id": item.job_id,
    }
    outcome = result.test_outcome.value if result.test_outcome else "incompetent"  # the worker failed
    if outcome == "killed" and result.output == "timeout":  # stopped by the timeout: not a kill
        return "timeout", entry
    if outcome == "killed":
        return "killed", entry
    if outcome == "incompetent" or result.worker_outcome.value != "normal":
        return "incompetent", entry
    reason = next(
        (
            e["reason"]
            for e in equivalents
            if e["module"] == module and e["operator"] == spec.operator_name and e["source"].strip() == text
        ),
        None,
    )
    return ("equivalent", {**entry, "reason": reason}) if reason else ("survived", entry)


def summarise(session: Session, equivalents: list[dict]) -> dict:
    """The module's counts so far, read from its session (safe while ``cosmic-ray exec`` writes to it)."""
    from cosmic_ray.work_db import WorkDB, use_db

    source = (session.scratch / session.module).read_text().splitlines()
    counts = dict.fromkeys(("killed", "timeout", "survived", "equivalent", "incompetent"), 0)
    listed: dict[str, list[dict]] = {"survived": [], "equivalent": [], "timeout": []}
    with use_db(str(session.db), WorkDB.Mode.open) as db:
        total = db.num_work_items
        for item, result in db.completed_work_items:
            kind, entry = classify(item, result, source, session.module, equivalents)
            counts[kind] += 1
            if kind in listed:
                listed[kind].append(entry)
    done = sum(counts.values())
    scored = counts["killed"] + counts["survived"]  # timeouts, equivalents and incompetents left out
    meta = session.meta
    return {
        "module": session.module,
        "tests": meta.get("tests", []),
        "generated": meta.get("generated", 0),
        "selected": meta.get("selected", 0),
        "annotations": meta.get("annotations", 0),
        "run": total,
        "done": done,
        "pending": total - done,
        **counts,
        "score": counts["killed"] / scored if scored else 1.0,
        "baseline_s": max(meta.get("baselines_s", [0.0])),
        "timeout_s": meta.get("timeout_s"),
        "retry_timeout_s": meta.get("retry_timeout_s"),
        "exec_s": round(meta.get("wall_s", 0.0), 1),
        "cpu_s": round(meta.get("cpu_s", 0.0), 1),
        "s_per_mutant": round(meta.get("wall_s", 0.0) / done, 2) if done else 0.0,
        "cpu_s_per_mutant": round(meta.get("cpu_s", 0.0) / done, 2) if done else 0.0,
        "survivors": listed["survived"],
        "equivalents": listed["equivalent"],
        "timeouts": listed["timeout"],
        "sampled": bool(meta.get("max_mutants") and meta.get("selected", 0) > total),
    }


def count_module(key: str, root: Path, scratch: Path) -> dict:
    """``--count``: the module's mutants of the selected operators, in a throwaway session."""
    from cosmic_ray.work_db import WorkDB, use_db

    module = f"{PKG}/{key}"
    config, db_path = scratch / "count.toml", scratch / "count.sqlite"
    db_path.unlink(missing_ok=True)
    write_config(config, module, 60.0, ["true"])
    done = cosmic_ray("init", str(config), str(db_path), cwd=root, env=dict(os.environ))
    if done.returncode != 0:
        raise SystemExit(f"cosmic-ray init failed for {module}:\n{done.stderr[-3000:]}")
    with use_db(str(db_path), WorkDB.Mode.open) as db:
        items = [w for w in db.work_items if w.mutations[0].operator_name in OPERATORS]
        spans = annotation_lines(root / module)
        in_annotations = sum(in_annotation(w.mutations[0], spans) for w in items)
        generated = db.num_work_items
    return {
        "module": module,
        "generated": generated,
        "selected": len(items) - in_annotations,
        "annotations": in_annotations,
    }


def markdown(results: list[dict], commit: str) -> str:
    lines = [
        f"Commit {commit}. Score: killed / (killed + survived); timeouts, equivalents and incompetents apart.",
        "",
        "| module | done / mutants | killed | survived | timeout | equivalent | incompetent | score | timeout s | CPU s | CPU s/mutant |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in results:
        state = "" if not r["pending"] else " (partial)"
        lines.append(
            f"| {r['module']}{' (sample)' if r['sampled'] else ''}{state} | {r['done']} / {r['run']} | {r['killed']} | "
            f"{r['survived']} | {r['timeout']} | {r['equivalent']} | {r['incompetent']} | {r['score']:.1%} | "
            f"{r['timeout_s']} | {r['cpu_s']:.0f} | {r['cpu_s_per_mutant']} |"
        )
    for r in results:
        for s in r["survivors"]:
            lines.append(f"- SURVIVED {r['module']}:{s['line']} {s['operator']} #{s['occurrence']}: `{s['source']}`")
        for s in r["timeouts"]:
            lines.append(f"- timeout {r['module']}:{s['line']} {s['operator']} #{s['occurrence']}: `{s['source']}`")
        for s in r["equivalents"]:
            lines.append(f"- equivalent {r['module']}:{s['line']} {s['operator']}: `{s['source']}` - {s['reason']}")
    return "\n".join(lines) + "\n"


def report(keys: list[str], args, commit: str) -> list[dict]:
    """Every started session among ``keys``, summarised (``--report``: runs nothing)."""
    equivalents = load_equivalents()
    results = []
    for key in keys:
        session = Session(args.sessions, key)
        if session.started and (session.scratch / session.module).exists():
            results.append(summarise(session, equivalents))
    write_reports(results, args.sessions, commit)
    return results


def write_reports(results: list[dict], out: Path, commit: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(results, indent=1))
    (out / "report.md").write_text(markdown(results, commit))


def _stop(signum, _frame) -> None:
    """SIGTERM (``kill PID``): the tests of the mutant being run go too (cosmic-ray starts them in a session of
    their own, out of reach of a signal to this process's group); the mutant gets no result, so the next run
    tests it again."""
    import psutil  # a dependency of dask's distributed

    for child in psutil.Process().children(recursive=True):
        with contextlib.suppress(psutil.Error):
            child.kill()
    raise SystemExit(128 + signum)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("modules", nargs="*", help="modules or folders under angio_sweep/ (default: all mapped)")
    parser.add_argument("--root", type=Path, default=ROOT, help="the git tree to mutate (default: this one)")
    parser.add_argument(
        "--sessions",
        type=Path,
        help="where the sessions are kept (default: results/mutation/sessions/<commit>/ of --root); "
        "the same command again continues there",
    )
    parser.add_argument("--max-mutants", type=int, default=0, help="a seeded random sample of at most N per module")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--timeout-factor", type=float, default=4.0, help="timeout per mutant = this x the slowest baseline (4)"
    )
    parser.add_argument("--timeout-floor", type=float, default=60.0, help="the least timeout, in seconds (60)")
    parser.add_argument(
        "--retry-factor", type=float, default=3.0, help="timeouts run once more with this x the timeout (3; 1: never)"
    )
    parser.add_argument(
        "--slice-minutes",
        type=float,
        default=0.0,
        help="at most this long per module and pass (0: each module to the end)",
    )
    parser.add_argument("--list", action="store_true", help="print the module -> tests map and exit")
    parser.add_argument("--count", action="store_true", help="count each module's mutants, run none")
    parser.add_argument("--report", action="store_true", help="summarise the sessions so far, run nothing")
    args = parser.parse_args(argv)
    root = args.root.resolve()
    if args.list:
        for key, tests in TESTS.items():
            print(f"{PKG}/{key}: {' '.join(tests)}")
        missing = unmapped(root)
        if missing:
            print(f"NOT MAPPED: {', '.join(missing)}")
        return 1 if missing else 0
    keys = expand(args.modules) or list(TESTS)
    if args.count:
        with tempfile.TemporaryDirectory(prefix="angio-mutation-count-") as tmp:
            results = [count_module(key, root, Path(tmp)) for key in keys]
        for r in results:
            print(
                f"{r['module']}: {r['selected']} to run ({r['generated']} generated, {r['annotations']} in annotations)"
            )
        print(f"total: {sum(r['selected'] for r in results)} mutants to run")
        return 0
    commit = tree_commit(root)
    args.sessions = (args.sessions or root / "results" / "mutation" / "sessions" / commit).resolve()
    if args.report:
        results = report(keys, args, commit)
        print((args.sessions / "report.md").read_text(), end="")
        return 0
    equivalents = load_equivalents()
    signal.signal(signal.SIGTERM, _stop)
    print(f"tree {root} at {commit}; sessions in {args.sessions}", flush=True)
    prepared: dict = {}
    left = list(keys)
    while left:  # passes over the modules, each module for at most --slice-minutes per pass
        for key in list(left):
            print(f"== {PKG}/{key}: tests {' '.join(TESTS[key])}", flush=True)
            if run_module(key, root, args, prepared):
                left.remove(key)
            r = summarise(prepared[key][0], equivalents)
            print(
                f"   {r['done']} of {r['run']} mutants (of {r['selected']} selected, {r['generated']} generated): "
                f"killed {r['killed']}, SURVIVED {r['survived']}, timeout {r['timeout']}, equivalent "
                f"{r['equivalent']}, incompetent {r['incompetent']}: score {r['score']:.1%}; {r['exec_s']:.0f} s, "
                f"{r['cpu_s']:.0f} CPU s ({r['cpu_s_per_mutant']} CPU s/mutant; timeout {r['timeout_s']} s)",
                flush=True,
            )
            for s in r["survivors"]:
                print(f"   SURVIVED line {s['line']} {s['operator']} #{s['occurrence']}: {s['source']}", flush=True)
            results = report(keys, args, commit)
    print(f"report: {args.sessions}/report.md")
    missed = [
        r["module"]
        for r in results
        if r["survived"]
        or r["timeout"]
        or r["score"] < next(g for p, g in GOALS.items() if r["module"].startswith(f"{PKG}/{p}"))
    ]
    if missed:
        print(f"goal missed, or survivors or timeouts left, in: {', '.join(missed)}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
