"""``angio-sweep bench-probe``: what opening files first in a separate process (``sweep.probe``) costs.

A sweep of ``--runs`` tiny runs (the tumour scene on 16 x 16) is computed once. Then, in rounds that
interleave the probe on and off (so that both see the same load), each a fresh process as a user types it:

* ``status`` and a ``run`` resume of the folder with its index (nothing to probe: the usual case);
* ``status`` and a ``run`` resume of a copy without its index (every file new: one child for the folder);
* ``run --verify`` (every file read back whole: in the child with the probe on, here with it off) beside a
  plain ``run`` resume.

Printed: the median seconds of each, the ratio of probe on to off, and the child's own cost (its start,
and per file with and without reading the data), measured in this process. The medians carry the
machine's noise; the ratios, taken in one run, are the figures to compare.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .scale import tiny_experiment

# the console script's entry point, with the probe on or off
ENTRY = (
    "import sys; from angio_sweep.sweep import probe; probe.ENABLED = {on}; "
    "from angio_sweep.cli.main import main; sys.argv[0] = 'angio-sweep'; sys.exit(main())"
)


def _timed(argv: list[str], on: bool) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", ENTRY.format(on=on), *argv], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    seconds = time.perf_counter() - t0
    if done.returncode not in (0, 1):
        raise RuntimeError(f"angio-sweep {' '.join(argv)} exited {done.returncode}: {done.stderr[-500:]}")
    return seconds


def _unindexed(folder: Path, copy: Path) -> Path:
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(folder, copy)
    (copy / "index.jsonl").unlink()
    return copy


def child_costs(folder: Path, repeat: int) -> dict[str, float]:
    """Seconds of a child's start, and per file of the folder without and with its data (medians)."""
    # deferred, start-up: `angio-sweep bench-probe --help` loads no netCDF
    from ..sweep import probe

    files = sorted(folder.glob("*.nc"))
    if len(files) < 2:
        raise ValueError("the child's cost per file needs at least 2 runs")
    out: dict[tuple[int, bool], list[float]] = {(n, data): [] for n in (1, len(files)) for data in (False, True)}
    for _ in range(repeat):
        for n, data in out:
            probe.forget(files)
            t0 = time.perf_counter()
            probe.probe_files(files[:n], data)
            out[n, data].append(time.perf_counter() - t0)
    one, all_ = (statistics.median(out[n, False]) for n in (1, len(files)))
    per_file = (all_ - one) / (len(files) - 1)
    one_data, all_data = (statistics.median(out[n, True]) for n in (1, len(files)))
    return {"start": one - per_file, "file": per_file, "file_data": (all_data - one_data) / (len(files) - 1)}


def main(args: argparse.Namespace) -> int:
    # deferred, start-up: loads xarray and numba
    from ..sweep.experiment import load_experiment
    from ..sweep.runner import SweepOptions, run_sweep

    with tempfile.TemporaryDirectory(prefix="angio-probe-") as tmp:
        root = Path(tmp)
        exp = root / "probe.toml"
        exp.write_text(tiny_experiment("probe", "opening the files", args.runs))
        folder = root / "out"
        run_sweep(load_experiment(exp), SweepOptions(out_dir=folder, mode="serial", quiet=True))
        copy = root / "copy"
        cases = {
            "status, indexed": lambda: ["status", str(folder)],
            "run resume, indexed": lambda: ["run", str(exp), "--out", str(folder), "--serial", "--quiet"],
            "status, no index": lambda: ["status", str(_unindexed(folder, copy))],
            "run resume, no index": lambda: ["run", str(exp), "--out", str(_unindexed(folder, copy)), "--serial"],
            "run --verify, indexed": lambda: ["run", str(exp), "--out", str(folder), "--serial", "--verify"],
        }
        times: dict[tuple[str, bool], list[float]] = {(c, on): [] for c in cases for on in (True, False)}
        for _ in range(args.repeat):
            for case, argv in cases.items():
                for on in (False, True):
                    times[case, on].append(_timed(argv(), on))
        costs = child_costs(folder, args.repeat)
    print(f"bench-probe: {args.runs} runs, median of {args.repeat} fresh processes each, probe off | on | on/off")
    for case in cases:
        off, on = (statistics.median(times[case, flag]) for flag in (False, True))
        print(f"  {case:<24} {off:7.3f} s | {on:7.3f} s | {on / off:5.2f}")
    plain = statistics.median(times["run resume, indexed", True])
    verify = statistics.median(times["run --verify, indexed", True])
    print(f"  run --verify / run resume (probe on): {verify / plain:.2f}")
    print(
        f"  the child: {costs['start']:.3f} s to start, then {costs['file'] * 1e3:.1f} ms per file "
        f"({costs['file_data'] * 1e3:.1f} ms reading its data)"
    )
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", type=int, default=12, metavar="N", help="runs of the sweep (at least 2; default 12)")
    parser.add_argument("--repeat", type=int, default=3, metavar="N", help="fresh processes of each (default 3)")


def command(args: argparse.Namespace) -> int:
    if args.runs < 2 or args.repeat < 1:
        print("error: --runs must be at least 2 and --repeat at least 1", file=sys.stderr)
        return 2
    return main(args)
