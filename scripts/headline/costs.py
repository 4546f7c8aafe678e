"""Wall time, compute and the runner's overhead per sample of finished result folders (issue 12's headline runs).

    python scripts/headline/costs.py results/morris-tumour results/morris-tumour-ode ...

Per folder, from its run log and run files:

* wall: the sweep's span, first ``sweep-start`` to last ``sweep-end`` (or last run's ``finish``) of the run log (an [explore] folder has one
  sweep per round of probes: the span covers them all, the search's own work between rounds included);
* slots: worker processes (the runner's ``backend-ready`` event);
* compute: the sum over the runs of ``elapsed`` at the last snapshot (the stepping loop from step 0, no set-up,
  no compilation), and of ``wall_time`` (the whole ``simulate.run``: set-up and numba's cache load included), and
  the CPU time of the computing thread (``cpu_time``);
* overhead per run: (slots x wall - sum of elapsed) / runs, and the same with ``wall_time`` (the runner alone:
  scheduling, locks, writing, the cluster's start and idle tail). Under load from other processes every
  wall-clock term also holds time spent waiting for a core.
"""

from __future__ import annotations

import sys
from datetime import datetime
from pathlib import Path

import numpy as np

from angio_sweep.sweep.runfile import open_run
from angio_sweep.sweep.runlog import read_log


def _t(event: dict) -> float:
    return datetime.fromisoformat(event["time"]).timestamp()


def costs(folder) -> dict:
    folder = Path(folder)
    log = read_log(folder)
    starts = [_t(e) for e in log if e["event"] == "sweep-start"]
    ends = [_t(e) for e in log if e["event"] == "sweep-end"]
    finishes = [_t(e) for e in log if e["event"] == "finish"]
    if finishes and (not ends or max(finishes) > max(ends)):  # stopped before its end: up to the last run
        ends.append(max(finishes))
    slots = max((int(e.get("slots", 1)) for e in log if e["event"] == "backend-ready"), default=1)
    rounds = sum(ends[i] - s for i, s in enumerate(starts) if i < len(ends))
    elapsed, wall, cpu, ok = [], [], [], 0
    for path in sorted(folder.glob("*.nc")):  # the run files (tables live in analysis/)
        with open_run(path) as ds:
            if ds.attrs.get("status") != "completed":
                continue
            ok += 1
            elapsed.append(float(ds["elapsed"].values[-1]))
            wall.append(float(ds.attrs["wall_time"]))
            cpu.append(float(ds.attrs.get("cpu_time", np.nan)))
    span = max(ends) - min(starts) if starts and ends else float("nan")
    n = max(ok, 1)
    return {
        "folder": str(folder),
        "runs": ok,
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


def main(argv) -> int:
    for folder in argv:
        c = costs(folder)
        print(
            f"{c['folder']}: {c['runs']} completed runs on {c['slots']} slot(s); wall {c['wall']:.0f} s "
            f"({c['wall'] / 60:.1f} min; inside sweeps {c['rounds']:.0f} s)"
        )
        print(
            f"  compute: sum of elapsed {c['sum_elapsed']:.0f} s, of wall_time {c['sum_wall_time']:.0f} s; "
            f"CPU of the computing threads {c['sum_cpu']:.0f} s ({c['mean_cpu']:.2f} s a run)"
        )
        print(
            f"  overhead per run: {c['overhead_elapsed']:.2f} s (slots x wall - sum of elapsed), "
            f"{c['overhead_wall_time']:.2f} s (slots x wall - sum of wall_time)"
        )
        print(f"  on {c['slots']} idle core(s) the CPU time alone would take {c['sum_cpu'] / c['slots'] / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
