"""``angio-sweep bench-scale``: what the orchestration costs on a design of thousands of tiny runs.

Builds a sweep of ``--runs`` tiny runs (the tumour scene on 16 x 16 for 10
steps: the compute is milliseconds, so what is measured is the runner, the
index and the readers), all computed for real by the serial runner, and prints
each figure beside its goal and beside the old code path:

* runner overhead per run: wall time minus the ``wall_time`` each run's
  ``simulate.run`` reports, on the first ``--real`` runs (their own folder),
  with its CPU time (all of it, and outside ``compute_run``), first with the
  run writer before ``runfile.write_netcdf`` (xarray's ``to_netcdf``, which
  writes the same file) as the baseline, in another folder;
* serial run of the whole design, and re-running it once complete;
* ``status`` (in this process, the command's work: ``sweep.status.status_lines``);
* ``open_sweep`` in a fresh process: seconds and the growth of its peak RSS
  over the imports (so that memory per run shows), at ``--real`` and at
  ``--runs`` runs: a figure that does not grow with the runs is the goal;
* the floor of one netCDF4 file per run: a run's dataset written as the runner writes it
  (``runfile.write_run``: atomic, fsync) beside the same variables with no attributes,
  compression or checksums, in CPU time: what no runner writing a file per run can go below;
* the baseline: ``status``, re-run and ``open_sweep`` with the run index
  disabled (``index.ENABLED = False``: every file is read, as before the
  index), on the ``--real``-run folder, since at thousands of runs it takes
  minutes and gigabytes.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .sweep import _load

TINY = """\
[experiment]
name = "{name}"
description = "bench-{name}: tiny runs, so that {what} is what costs"
scene = "tumour"
[grid]
shape = [16, 16]
[time]
t_end = 0.02
dt = 0.002
[output]
field_interval = 0.01
cell_interval = 0.01
[sweep]
replicates = {runs}
"""


def tiny_experiment(name: str, what: str, runs: int) -> str:
    """The benchmarks' experiment of ``runs`` runs of a few milliseconds each, where ``what`` is measured."""
    return TINY.format(name=name, what=what, runs=runs)


GOALS = {"overhead": 5e-3, "status": 2.0, "open": 5.0}
# measured before the run index (0.3.0 added it): 500 tiny runs on 2 cores
BEFORE_INDEX_500 = {"serial": 11.6, "overhead": 20e-3, "status": 4.9, "open": 12.7, "open_rss": 0.6e9, "rerun": 5.0}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", type=int, default=5000, help="runs in the design (default: 5000)")
    parser.add_argument(
        "--real", type=int, default=500, help="runs of the overhead measurement and of the baseline (default: 500)"
    )
    parser.add_argument("--out", type=Path, help="keep the folders here (default: a temporary folder, removed)")


def _experiment(root: Path, runs: int):
    # deferred, start-up: `angio-sweep bench-scale --help` loads no pydantic
    from ..sweep.experiment import load_experiment

    path = root / f"scale-{runs}.toml"
    path.write_text(tiny_experiment("scale", "the orchestration", runs))
    return load_experiment(path)


def _sweep(experiment, folder: Path) -> tuple[float, float, int, float, float]:
    """(wall seconds, seconds inside simulate.run, runs computed, process CPU seconds, CPU seconds of the
    runs' compute_run: simulating and building each dataset, the ``cpu_time`` attribute) of a serial sweep
    into ``folder``. CPU figures are what a loaded machine does not inflate: wall time waits for a core
    whenever other processes hold both."""
    # deferred, start-up: `angio-sweep bench-scale --help` loads no xarray
    from ..sweep.runfile import inspect_run

    # deferred, start-up: `angio-sweep bench-scale --help` loads no xarray and pydantic
    from ..sweep.runner import SweepOptions, run_sweep

    t0, cpu0 = time.perf_counter(), time.process_time()
    result = run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True))
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    computed = [o for o in result.outcomes if not o.skipped]
    bad = [o for o in result.outcomes if o.status != "completed"]
    if bad:
        print(f"  warning: {len(bad)} runs did not complete, e.g. {bad[0].failure_reason}")
    compute_cpu = sum(
        float(inspect_run(o.path, verify=False, look=lambda ds: ds.attrs.get("cpu_time", 0.0))[1] or 0.0)
        for o in computed
    )
    return wall, sum(o.wall_time for o in computed), len(computed), cpu, compute_cpu


def _to_netcdf_writer():
    """The run writer before write_netcdf (xarray's to_netcdf, the same file): the writer's baseline."""
    # deferred, start-up: `angio-sweep bench-scale --help` loads no xarray
    from ..sweep import runfile

    @contextlib.contextmanager
    def old():
        lean = runfile.write_netcdf
        runfile.write_netcdf = lambda ds, path, encoding: ds.to_netcdf(
            path, engine=runfile.ENGINE, format="NETCDF4", encoding=encoding
        )
        try:
            yield
        finally:
            runfile.write_netcdf = lean

    return old()


def _overhead_rows(label: str, r: int, measured: tuple, baseline: str = "") -> None:
    wall, compute, n, cpu, compute_cpu = measured
    _row(f"runner overhead per run ({label})", f"{(wall - compute) / n * 1e3:.1f} ms", "<= 5 ms", baseline)
    _row("  CPU per run, all", f"{cpu / n * 1e3:.1f} ms", "-", "")
    _row(
        "  CPU per run outside compute_run",
        f"{(cpu - compute_cpu) / n * 1e3:.1f} ms",
        "-",
        "(writing the file, index, log, locks)",
    )


def _status(folder: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of ``angio-sweep status``'s work in this process: the manifest, every run's state
    (each file read back once, then the run index) and the report (``sweep.status.status_lines``)."""
    # deferred, start-up: `angio-sweep bench-scale --help` loads no xarray
    from ..sweep.folder import read_manifest

    # deferred, start-up: `angio-sweep bench-scale --help` loads no xarray
    from ..sweep.status import status_lines

    t0, cpu0 = time.perf_counter(), time.process_time()
    status_lines(folder, read_manifest(folder))
    return time.perf_counter() - t0, time.process_time() - cpu0


def _file_floor(folder: Path, repeats: int = 50) -> tuple[float, float, int]:
    """CPU seconds per file of (the runner's write of a run of ``folder``, the bare netCDF4 file of its
    variables: no attributes, filters or chunking) and the number of variables."""
    # deferred, start-up: `angio-sweep bench-scale --help` loads no xarray
    from ..sweep import runfile

    ds = runfile.read_run(next(folder.glob("*.nc")))
    bare = ds.copy()
    bare.attrs = {}
    for var in bare.variables.values():
        var.attrs = {}
    bare_encoding = {
        name: {**enc, "zlib": False, "fletcher32": False, "shuffle": False, "contiguous": True, "chunksizes": None}
        for name, enc in runfile.encoding_for(bare).items()
    }
    with tempfile.TemporaryDirectory(prefix="angio-floor-") as tmp:

        def per_file(write) -> float:
            write(Path(tmp) / "warm-up.nc")
            cpu0 = time.process_time()
            for i in range(repeats):
                write(Path(tmp) / f"{i}.nc")
            return (time.process_time() - cpu0) / repeats

        as_written = per_file(lambda path: runfile.write_run(ds, path))
        floor = per_file(lambda path: runfile.write_netcdf(bare, path, bare_encoding))
    return as_written, floor, len(ds.variables)


def _secs(wall: float, cpu: float) -> str:
    return f"{wall:.2f} s (CPU {cpu:.2f})"


def _open_probe(folder: Path, index: bool) -> dict:
    """open_sweep in a fresh process: seconds, resident memory after the imports and after opening."""
    script = (
        "import json, resource, sys, time\n"
        "from angio_sweep.sweep import index\n"
        "import angio_sweep.api as api, dask.array, xarray\n"
        f"index.ENABLED = {index!r}\n"
        "rss = lambda: int(open('/proc/self/statm').read().split()[1]) * resource.getpagesize()\n"
        "before = rss(); t0 = time.perf_counter(); cpu0 = time.process_time()\n"
        f"ds = api.open_sweep({str(folder)!r})\n"
        "seconds, cpu = time.perf_counter() - t0, time.process_time() - cpu0\n"
        "print(json.dumps({'seconds': seconds, 'cpu': cpu, 'before': before, 'after': rss(),\n"
        "                  'runs': int(ds.run_id.size)}))\n"
    )
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(
            filter(None, [str(Path(__file__).resolve().parents[2]), os.environ.get("PYTHONPATH")])
        ),
    }
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"open_sweep probe failed: {done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _disabled_index():
    # deferred, start-up: `angio-sweep bench-scale --help` loads no xarray
    from ..sweep import index

    @contextlib.contextmanager
    def disabled():
        index.ENABLED = False
        try:
            yield
        finally:
            index.ENABLED = True

    return disabled()


def _row(what: str, value: str, goal: str, baseline: str) -> None:
    print(f"  {what:<46} {value:>20}   goal {goal:<12} baseline {baseline}", flush=True)


def _rss_growth(probe: dict) -> str:
    return f"{(probe['after'] - probe['before']) / 1e6:.0f} MB"


def main(args: argparse.Namespace) -> int:
    """Each figure is printed as soon as it is measured (at thousands of runs on a busy machine this takes long)."""
    if args.real < 2 or args.runs < args.real:
        raise ValueError("need 2 <= --real <= --runs")
    with tempfile.TemporaryDirectory(prefix="angio-scale-") as tmp:
        root = Path(args.out) if args.out else Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        small, big = _experiment(root, args.real), _experiment(root, args.runs)
        r, N = args.real, args.runs
        print(
            f"bench-scale: {N} runs of the tumour scene on {big.runs[0].grid.shape}, "
            f"{big.runs[0].time.steps} steps each; overhead and baseline on {r} runs; "
            f"{os.cpu_count()} cores, load average {_load()} before",
            flush=True,
        )
        print(
            f"  (before the run index, 0.2.0, 500 runs: serial {BEFORE_INDEX_500['serial']} s, "
            f"{BEFORE_INDEX_500['overhead'] * 1e3:.0f} ms/run overhead, status {BEFORE_INDEX_500['status']} s, "
            f"open_sweep {BEFORE_INDEX_500['open']} s and {BEFORE_INDEX_500['open_rss'] / 1e9:.1f} GB, "
            f"re-run {BEFORE_INDEX_500['rerun']} s)",
            flush=True,
        )
        _sweep(_experiment(root, 1), root / "warm-up")  # numba's compilation (or cache loading): not the runner's

        with _to_netcdf_writer():
            old = _sweep(small, root / "real-to_netcdf")
        _overhead_rows(f"{r}, baseline: to_netcdf writer", r, old)
        measured = _sweep(small, root / "real")
        wall = measured[0]
        _overhead_rows(f"{r}", r, measured, f"{BEFORE_INDEX_500['overhead'] * 1e3:.0f} ms (0.2.0, before the index)")
        _row(
            f"serial run ({r})",
            f"{wall:.1f} s",
            "-",
            f"{old[0]:.1f} s (to_netcdf writer); {BEFORE_INDEX_500['serial']} s (0.2.0, 500 runs)",
        )
        as_written, floor, n_vars = _file_floor(root / "real")
        _row("  CPU per run file, as written", f"{as_written * 1e3:.1f} ms", "-", "(write_run: atomic, fsync)")
        _row(
            "  CPU per bare netCDF4 file",
            f"{floor * 1e3:.1f} ms",
            "-",
            f"(the same {n_vars} variables, no attributes, filters or chunks: a file-per-run runner's floor)",
        )
        with _disabled_index():
            rerun_old = _sweep(small, root / "real")
            status_old = _status(root / "real")
        open_old = _open_probe(root / "real", index=False)
        rerun = _sweep(small, root / "real")
        _row(
            f"re-run complete ({r})",
            _secs(rerun[0], rerun[3]),
            "-",
            f"{_secs(rerun_old[0], rerun_old[3])} (no index, {r})",
        )
        _row(f"status ({r})", _secs(*_status(root / "real")), "-", f"{_secs(*status_old)} (no index, {r})")
        opened = _open_probe(root / "real", index=True)
        _row(
            f"open_sweep ({r})",
            _secs(opened["seconds"], opened["cpu"]),
            "-",
            f"{_secs(open_old['seconds'], open_old['cpu'])} (no index, {r})",
        )
        _row(
            f"open_sweep RSS growth ({r})",
            _rss_growth(opened),
            "flat in runs",
            f"{_rss_growth(open_old)} (no index, {r})",
        )

        big_wall, big_compute, big_n, big_cpu, big_compute_cpu = _sweep(big, root / "design")
        _row(
            f"serial run ({N}, {big_n} computed)",
            f"{big_wall:.1f} s",
            "-",
            f"{(big_wall - big_compute) / max(big_n, 1) * 1e3:.1f} ms/run overhead "
            f"(CPU {big_cpu / max(big_n, 1) * 1e3:.1f} ms/run, "
            f"{(big_cpu - big_compute_cpu) / max(big_n, 1) * 1e3:.1f} outside compute_run)",
        )
        rerun = _sweep(big, root / "design")
        _row(f"re-run complete ({N})", _secs(rerun[0], rerun[3]), "-", "")
        _row(f"status ({N})", _secs(*_status(root / "design")), "<= 2 s", "")
        opened = _open_probe(root / "design", index=True)
        _row(f"open_sweep ({N})", _secs(opened["seconds"], opened["cpu"]), "<= 5 s", "")
        _row(f"open_sweep RSS growth ({N})", _rss_growth(opened), "flat in runs", "")
        print(
            f"  resident memory of the open_sweep process ({N}): {opened['after'] / 1e6:.0f} MB "
            f"({opened['before'] / 1e6:.0f} MB after the imports); load average {_load()} after"
        )
    return 0


def command(args: argparse.Namespace) -> int:
    return main(args)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    raise SystemExit(main(parser.parse_args()))
