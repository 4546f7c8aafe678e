"""What a finished results folder cost: wall time, compute, and the runner's overhead per run.

    angio-sweep costs DIR [DIR ...]

Per folder, from its run log and run files:

* wall: the sweep's span, first ``sweep-start`` to last ``sweep-end`` (or the last run's ``finish``) of the
  run log (an [explore] folder has one sweep per round of probes: the span covers them all, the search's
  own work between rounds included);
* slots: worker processes (the runner's ``backend-ready`` event);
* compute: the sum over the completed runs of ``elapsed`` at the last snapshot (the stepping loop from
  step 0: no set-up, no compilation), of ``wall_time`` (the whole simulation: set-up and numba's cache load
  included), and of the CPU time of the computing thread (``cpu_time``);
* overhead per run: (slots x wall - sum of elapsed) / runs, and the same with ``wall_time`` (the runner
  alone: scheduling, locks, writing, a cluster's start and idle tail). Where other processes load the
  machine, every wall-clock term also holds time spent waiting for a core.
"""

from __future__ import annotations

import argparse
import math
import sys
from datetime import datetime
from pathlib import Path

from ..sweep.runfile import open_run
from ..sweep.runlog import read_log


def _t(event: dict) -> float:
    return datetime.fromisoformat(event["time"]).timestamp()


def folder_costs(folder) -> dict:
    """The figures of the module docstring for one results folder."""
    folder = Path(folder)
    log = read_log(folder)
    starts = [_t(e) for e in log if e["event"] == "sweep-start"]
    ends = [_t(e) for e in log if e["event"] == "sweep-end"]
    finishes = [_t(e) for e in log if e["event"] == "finish"]
    if finishes and (not ends or max(finishes) > max(ends)):  # stopped before its end: up to the last run
        ends.append(max(finishes))
    slots = max((int(e.get("slots", 1)) for e in log if e["event"] == "backend-ready"), default=1)
    rounds = sum(ends[i] - s for i, s in enumerate(starts) if i < len(ends))
    elapsed, wall, cpu = [], [], []
    for path in sorted(folder.glob("*.nc")):  # the run files (derived tables live in analysis/)
        with open_run(path) as ds:
            if ds.attrs.get("status") != "completed":
                continue
            elapsed.append(float(ds["elapsed"].values[-1]))
            wall.append(float(ds.attrs["wall_time"]))
            cpu.append(float(ds.attrs.get("cpu_time", math.nan)))
    span = max(ends) - min(starts) if starts and ends else math.nan
    n = max(len(elapsed), 1)
    return {
        "folder": str(folder),
        "runs": len(elapsed),
        "slots": slots,
        "wall": span,
        "rounds": rounds,
        "sum_elapsed": sum(elapsed),
        "sum_wall_time": sum(wall),
        "sum_cpu": sum(cpu),
        "overhead_elapsed": (slots * span - sum(elapsed)) / n,
        "overhead_wall_time": (slots * span - sum(wall)) / n,
        "mean_cpu": sum(cpu) / n,
    }


def report(c: dict) -> str:
    return "\n".join(
        [
            f"{c['folder']}: {c['runs']} completed runs on {c['slots']} slot(s); wall {c['wall']:.0f} s "
            f"({c['wall'] / 60:.1f} min; inside sweeps {c['rounds']:.0f} s)",
            f"  compute: sum of elapsed {c['sum_elapsed']:.0f} s, of wall_time {c['sum_wall_time']:.0f} s; "
            f"CPU of the computing threads {c['sum_cpu']:.0f} s ({c['mean_cpu']:.2f} s a run)",
            f"  overhead per run: {c['overhead_elapsed']:.2f} s (slots x wall - sum of elapsed), "
            f"{c['overhead_wall_time']:.2f} s (slots x wall - sum of wall_time)",
            f"  on {c['slots']} idle core(s) the CPU time alone would take {c['sum_cpu'] / c['slots'] / 60:.1f} min",
        ]
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folders", nargs="+", type=Path, metavar="DIR", help="results folders")


def command(args: argparse.Namespace) -> int:
    missing = [f for f in args.folders if not f.is_dir()]
    if missing:
        print(f"error: {missing[0]}: not a results folder (no such directory)", file=sys.stderr)
        return 2
    for folder in args.folders:
        print(report(folder_costs(folder)), flush=True)
    return 0
