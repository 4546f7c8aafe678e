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
import atexit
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
from dataclasses import dataclass
from pathlib import Path

from forkserver import Client
from mapping import GOALS, JIT_ON, PKG, PYTEST_EXTRA, TESTS, expand, unmapped
from mutants import count_module, select, write_config
from selection import Selection
from sessions import (
    Session,
    forget,
    load_equivalents,
    pending_ids,
    recheck,
    report,
    reuse,
    source_digest,
    summarise,
    timeouts_of,
)
from worker import test_mutant, tests_to_run

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent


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


@dataclass
class Prepared:
    """A module ready to run: its session, the tests' environment and command, the coverage map and the
    warm pytest."""

    session: Session
    env: dict
    pytest: list[str]
    selection: Selection
    _client: Client | None = None

    @property
    def client(self) -> Client:
        """The module's warm pytest, started when first needed (one at a time: each holds the libraries)."""
        if self._client is None:
            self._client = Client(self.session.scratch, self.env)
        return self._client

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    @property
    def base_args(self) -> list[str]:
        """pytest's options without the python, ``-m pytest`` and the test files."""
        return self.pytest[3 : len(self.pytest) - len(self.session.meta["tests"])]


def prepare(key: str, root: Path, args) -> Prepared:
    """A fresh scratch copy, the baseline (the unmutated tests under coverage, timed: the map of which test
    executes which line), the selection the first time, and the warm pytest."""
    session = Session(args.sessions, key)
    session.dir.mkdir(parents=True, exist_ok=True)
    scratch_copy(root, session.scratch)
    tests = [t for t in TESTS[key] if (session.scratch / t).exists()]
    pytest = pytest_command(key, tests)
    env = environ(session.scratch, key)
    sample = {"max_mutants": args.max_mutants, "seed": args.seed}
    if session.started and any(session.meta.get(k) != v for k, v in sample.items()):
        raise SystemExit(f"{session.dir} holds another sample ({sample}); give another --sessions folder")
    digest = source_digest(session.scratch / session.module)
    if session.started and session.meta.setdefault("source_sha256", digest) != digest:
        raise SystemExit(
            f"{session.module} differs from the source {session.dir} was made from; its results do not apply. "
            "Give another --sessions folder (--reuse-from takes over the modules that did not change)."
        )
    coverage_map = session.dir / "coverage.json"
    t0, cpu0 = time.monotonic(), _children_cpu()
    baseline = subprocess.run(
        [sys.executable, str(HERE / "selection.py"), session.module, str(coverage_map), *pytest[3:]],
        cwd=session.scratch,
        env=env,
        capture_output=True,
        text=True,
    )
    baseline_s, baseline_cpu = time.monotonic() - t0, _children_cpu() - cpu0
    if baseline.returncode != 0:
        raise SystemExit(f"{session.module}: the unmutated tests fail; fix them first:\n{baseline.stdout[-3000:]}")
    if not session.started:
        config = session.dir / "cosmic-ray.toml"
        write_config(config, session.module, 60.0, pytest)
        select(session, config, env, args)
        session.meta["source_sha256"] = digest
    session.meta.setdefault("baselines_s", []).append(round(baseline_s, 1))
    session.meta.setdefault("baselines_cpu_s", []).append(round(baseline_cpu, 1))
    session.meta["tests"] = tests
    session.meta["command"] = shlex.join(pytest)
    session.save()
    jit = env.get("NUMBA_DISABLE_JIT") != "1"
    selection = Selection(json.loads(coverage_map.read_text()), (session.scratch / session.module).read_text(), jit)
    return Prepared(session, env, pytest, selection)


def mutant_timeout(prep: Prepared, tests: list[str], args) -> float:
    """``--timeout-factor`` x the chosen tests' time in the baseline (under coverage, so on the safe side), at
    least ``--timeout-floor``."""
    seconds = sum(prep.selection.durations.get(t, 0.0) for t in tests)
    return max(args.timeout_floor, args.timeout_factor * seconds)


def execute(prep: Prepared, job_ids: list[str], deadline: float, args, factor: float = 1.0) -> None:
    """Run these mutants in turn, each result stored as it comes, until ``deadline`` (``time.monotonic()``;
    0: none). ``factor`` lengthens the timeout (the retry of the timeouts)."""
    from cosmic_ray.work_db import WorkDB, use_db

    session = prep.session
    saved_cwd = os.getcwd()
    os.chdir(session.scratch)  # the work items name the module relative to the scratch copy
    durations = session.meta.setdefault("durations", {})
    every = set(session.meta.get("recheck", []))
    log = session.dir / "last-mutant.log"
    try:
        with use_db(str(session.db), WorkDB.Mode.open) as db:
            items = {w.job_id: w for w in db.work_items}
            for job_id in job_ids:
                if deadline and time.monotonic() > deadline:
                    break
                item = items[job_id]
                _, chosen = tests_to_run(item, prep.selection, job_id in every)
                timeout = factor * mutant_timeout(prep, chosen, args)
                t0 = time.monotonic()
                result, cpu, kind, ran = test_mutant(
                    item, prep.client, prep.selection, prep.base_args, timeout, log, every=job_id in every
                )
                db.set_result(job_id, result)
                wall = time.monotonic() - t0  # CPU time (from the warm pytest): what a loaded machine hides
                durations[job_id] = [round(wall, 2), round(cpu, 2), round(timeout), kind, ran]
                session.meta["wall_s"] += wall
                session.meta["cpu_s"] += cpu
                session.save()
    finally:
        os.chdir(saved_cwd)


def run_module(key: str, root: Path, args, prepared: dict) -> bool:
    """Run the module's pending mutants until ``deadline``, then (once) its timeouts with a longer timeout: a
    mutant stopped by the timeout again stays a 'timeout', never a kill. True when nothing is left to run."""
    from cosmic_ray.work_db import WorkDB, use_db

    if key not in prepared:
        prepared[key] = prepare(key, root, args)
    prep = prepared[key]
    session = prep.session
    deadline = time.monotonic() + 60 * args.slice_minutes if args.slice_minutes else 0.0  # the baseline apart
    pending = pending_ids(session, args.seed)
    total = len(session.meta["selected_ids"])
    print(
        f"   baseline {session.meta['baselines_s'][-1]:.0f} s ({session.meta['baselines_cpu_s'][-1]:.0f} CPU s) "
        f"under coverage; {len(pending)} of {total} to run",
        flush=True,
    )
    try:
        execute(prep, pending, deadline, args)
    finally:
        prep.close()
    if pending_ids(session, args.seed):
        return False
    with use_db(str(session.db), WorkDB.Mode.open) as db:
        retried = set(session.meta.setdefault("retried", []))
        again = [j for j in timeouts_of(db) if j not in retried]
        if again and args.retry_factor > 1:
            print(f"   {len(again)} timeout(s): once more with {args.retry_factor} x the timeout", flush=True)
            forget(db, again)
    if again and args.retry_factor > 1:
        session.meta["retried"] += again
        session.save()
        try:
            execute(prep, again, 0.0, args, factor=args.retry_factor)
        finally:
            prep.close()
    return True


def compare(keys: list[str], root: Path, args) -> None:
    """``--compare N``: N mutants of each module (the first of its seeded order), each tested both ways in
    turn, under the same load: as cosmic-ray does it (a cold ``pytest -x`` of every focused test) and as this
    driver does it (the tests that execute the mutant, fastest first, in the warm pytest). Prints the CPU
    seconds of both and whether the outcomes agree; nothing is stored in the sessions."""
    from cosmic_ray.mutating import mutate_and_test
    from cosmic_ray.work_db import WorkDB, use_db

    rows = []
    for key in keys:
        prep = prepare(key, root, args)
        session = prep.session
        order = sorted(session.meta["selected_ids"])
        random.Random(args.seed).shuffle(order)
        with use_db(str(session.db), WorkDB.Mode.open) as db:
            items = {w.job_id: w for w in db.work_items}
        saved_env, saved_cwd = dict(os.environ), os.getcwd()
        os.environ.clear()
        os.environ.update(prep.env)  # cosmic-ray passes its own environment on to the tests
        os.chdir(session.scratch)
        try:
            for job_id in order[: args.compare]:
                item = items[job_id]
                timeout = mutant_timeout(prep, prep.selection.tests, args)
                cpu0 = _children_cpu()
                old = mutate_and_test(item.mutations, shlex.join(prep.pytest), timeout)
                old_cpu = _children_cpu() - cpu0
                new, new_cpu, kind, ran = test_mutant(
                    item, prep.client, prep.selection, prep.base_args, timeout, session.dir / "last-mutant.log"
                )
                row = {
                    "module": session.module,
                    "line": item.mutations[0].start_pos[0],
                    "operator": item.mutations[0].operator_name,
                    "old": old.test_outcome.value if old.test_outcome else "incompetent",
                    "old_cpu_s": round(old_cpu, 2),
                    "new": new.test_outcome.value if new.test_outcome else "incompetent",
                    "new_cpu_s": round(new_cpu, 2),
                    "selection": kind,
                    "tests": ran,
                }
                rows.append(row)
                print(
                    f"{row['module']}:{row['line']} {row['operator']}: {row['old']} {row['old_cpu_s']} CPU s -> "
                    f"{row['new']} {row['new_cpu_s']} CPU s ({kind}, {ran} tests)",
                    flush=True,
                )
        finally:
            os.chdir(saved_cwd)
            os.environ.clear()
            os.environ.update(saved_env)
            prep.close()
    old_total, new_total = sum(r["old_cpu_s"] for r in rows), sum(r["new_cpu_s"] for r in rows)
    agree = sum(r["old"] == r["new"] for r in rows)
    (args.sessions / "compare.json").write_text(json.dumps(rows, indent=1))
    print(
        f"{len(rows)} mutants: {old_total / len(rows):.2f} CPU s per mutant cold and whole, "
        f"{new_total / len(rows):.2f} warm and selected: {old_total / max(new_total, 1e-9):.1f}x less CPU; "
        f"outcomes agree for {agree} of {len(rows)}"
    )


def claim(session_dir: Path) -> bool:
    """One run per module: a run given a module that another live run of the same sessions folder is
    testing skips it (both would write the same scratch copy). The claim is a pid file, released at exit."""
    import psutil  # a dependency of dask's distributed

    path = session_dir / "running.pid"
    session_dir.mkdir(parents=True, exist_ok=True)
    try:
        other = int(path.read_text())
    except (OSError, ValueError):
        other = 0
    if other and other != os.getpid() and psutil.pid_exists(other):
        return False
    path.write_text(str(os.getpid()))
    atexit.register(_release, path)
    return True


def _release(path: Path) -> None:
    with contextlib.suppress(OSError, ValueError):
        if int(path.read_text()) == os.getpid():
            path.unlink()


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
        "--timeout-factor",
        type=float,
        default=4.0,
        help="timeout per mutant = this x its tests' time in the baseline (4)",
    )
    parser.add_argument("--timeout-floor", type=float, default=30.0, help="the least timeout, in seconds (30)")
    parser.add_argument(
        "--retry-factor", type=float, default=3.0, help="timeouts run once more with this x the timeout (3; 1: never)"
    )
    parser.add_argument(
        "--slice-minutes",
        type=float,
        default=0.0,
        help="at most this long per module and pass (0: each module to the end)",
    )
    parser.add_argument(
        "--recheck",
        action="store_true",
        help="test the survivors and timeouts so far again, against every focused test of the tree now",
    )
    parser.add_argument("--reuse-from", type=Path, help="take over this sessions folder's unchanged modules")
    parser.add_argument("--reuse-root", type=Path, help="the tree --reuse-from's sessions were made from")
    parser.add_argument(
        "--compare", type=int, default=0, help="test N mutants per module both cold and warm; print the CPU ratio"
    )
    parser.add_argument("--list", action="store_true", help="print the module -> tests map and exit")
    parser.add_argument("--count", action="store_true", help="count each module's mutants, run none")
    parser.add_argument("--report", action="store_true", help="summarise the sessions so far, run nothing")
    args = parser.parse_args(argv)
    root = args.root = args.root.resolve()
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
    if args.compare:
        compare(keys, root, args)
        return 0
    if args.reuse_from:
        if not args.reuse_root:
            raise SystemExit("--reuse-from needs --reuse-root, the tree its sessions were made from")
        args.reuse_from, args.reuse_root = args.reuse_from.resolve(), args.reuse_root.resolve()
        reuse(keys, args)
    if args.recheck:
        recheck(keys, args)
    equivalents = load_equivalents()
    signal.signal(signal.SIGTERM, _stop)
    print(f"tree {root} at {commit}; sessions in {args.sessions}", flush=True)
    prepared: dict[str, Prepared] = {}
    results: list[dict] = []
    left = list(keys)
    while left:  # passes over the modules, each module for at most --slice-minutes per pass
        for key in list(left):
            if not claim(Session(args.sessions, key).dir):
                print(f"== {PKG}/{key}: another run of this sessions folder is testing it; skipped", flush=True)
                left.remove(key)
                continue
            print(f"== {PKG}/{key}: tests {' '.join(TESTS[key])}", flush=True)
            if run_module(key, root, args, prepared):
                left.remove(key)
            r = summarise(prepared[key].session, equivalents)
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
