"""``angio-sweep bench-sweep``: what the sweep runner costs on the paper sweep.

Runs ``experiments/paper-sweep.toml`` (or a reduced copy of it) twice into a
temporary folder, serially in this process and on a LocalCluster of worker
processes, and prints

* total wall time of each and the speed-up,
* the runner's overhead per run: its wall time per run minus the time
  ``simulate.run`` reports for the run itself (``wall_time`` attribute); for
  dask, the workers' busy time is compared with workers x wall time,
* whether numba recompiled: seconds per step of the first run in each process
  against the median of the others (a recompile costs seconds, not milliseconds),
* size on disk per run (compressed netCDF4: zlib level 4 with shuffle on float
  arrays, one chunk per snapshot; see ``storage``).

The full sweep (54 runs at 256 x 256 to t = 30) takes a long time on a laptop,
so ``--grid``, ``--t-end``, ``--replicates`` and ``--subset`` shrink it. A
reduced benchmark says so and extrapolates the times to the full sweep: each
kind of run (stepper, grid, cells) is timed for ``estimate.PROBE_STEPS`` steps at
full size, a run costs that per step times its steps (a reduced grid's per-step
cost does not scale: fixed costs per step dominate small grids), the runner's
overheads are the ones measured, and the dask time is the makespan of the runs
on the workers plus the measured cluster start. Sizes are not extrapolated
(compression depends on the fields); ``--size-probe`` runs one full-size PDE
and one ODE run and measures their size and time directly.
"""

from __future__ import annotations

import argparse
import copy
import datetime
import math
import os
import statistics
import tempfile
import time
import tomllib
from pathlib import Path

from ..sweep.runlog import read_log

PAPER_SWEEP = Path(__file__).resolve().parents[2] / "experiments" / "paper-sweep.toml"
PAPER_GRID, PAPER_T_END, PAPER_REPLICATES = 256, 30.0, 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--file", type=Path, default=PAPER_SWEEP, help="the sweep (default: experiments/paper-sweep.toml)"
    )
    parser.add_argument("--grid", type=int, help="grid points per axis (default: the file's, 256)")
    parser.add_argument("--t-end", type=float, help="end time (default: the file's, 30)")
    parser.add_argument("--replicates", type=int, help="replicates (default: the file's, 3)")
    parser.add_argument(
        "--subset",
        action="append",
        default=[],
        metavar="AXIS=V1,V2",
        help="keep only these labels of an axis, e.g. --subset mu=10 --subset vegf=none,tumour",
    )
    parser.add_argument("--workers", type=int, default=2, help="local dask worker processes (default: 2)")
    parser.add_argument(
        "--size-probe",
        action="store_true",
        help="also run one full-size PDE and one ODE run to measure size and time per run",
    )
    parser.add_argument("--out", type=Path, help="keep the results here (default: a temporary folder, removed)")


# --- the reduced sweep ------------------------------------------------------------------


def _label_matches(label, wanted: list[str]) -> bool:
    return any(str(label) == w or (isinstance(label, (int, float)) and _number(w) == float(label)) for w in wanted)


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def reduced_document(
    document: dict, grid: int | None, t_end: float | None, replicates: int | None, subset: list[str]
) -> dict:
    """The sweep document with a smaller grid, end time, replicate count or axes."""
    doc = copy.deepcopy(document)
    if grid is not None:
        doc.setdefault("grid", {})["shape"] = [grid, grid]
    if t_end is not None:
        doc.setdefault("time", {})["t_end"] = t_end
        output = doc.setdefault("output", {})
        for key, default in (("field_interval", 1.0), ("cell_interval", 0.1)):
            output[key] = min(output.get(key, default), t_end)
    if replicates is not None:
        doc["sweep"].pop("seeds", None)
        doc["sweep"]["replicates"] = replicates
    for spec in subset:
        name, _, values = spec.partition("=")
        wanted = [v.strip() for v in values.split(",") if v.strip()]
        axes = [a for a in doc["sweep"].get("axes", []) if a.get("name") == name]
        if not axes or not wanted:
            raise ValueError(f"--subset {spec!r}: expected AXIS=V1,V2 with an axis of the sweep")
        axis = axes[0]
        labels = axis.get("labels", axis["values"])
        keep = [i for i, label in enumerate(labels) if _label_matches(label, wanted)]
        if not keep:
            raise ValueError(f"--subset {spec!r}: no label of axis {name!r} matches ({labels})")
        axis["values"] = [axis["values"][i] for i in keep]
        if "labels" in axis:
            axis["labels"] = [axis["labels"][i] for i in keep]
    return doc


# --- measuring ---------------------------------------------------------------------------


def _timed_sweep(experiment, folder: Path, mode: str, workers: int):
    # deferred, start-up: `angio-sweep bench-sweep --help` loads no xarray and pydantic
    from ..sweep.runner import SweepOptions, run_sweep

    t0 = time.perf_counter()
    result = run_sweep(experiment, SweepOptions(out_dir=folder, mode=mode, workers=workers, quiet=True))
    return time.perf_counter() - t0, result


def _run_attrs(result) -> list[dict]:
    # deferred, start-up: `angio-sweep bench-sweep --help` loads no xarray
    from ..sweep.runfile import open_run

    out = []
    for outcome in result.outcomes:
        with open_run(outcome.path) as ds:
            attrs = dict(ds.attrs)
            attrs["_bytes"] = outcome.path.stat().st_size
            attrs["_raw_bytes"] = int(sum(v.nbytes for v in ds.variables.values()))
        out.append(attrs)
    return out


def _first_vs_rest(attrs: list[dict]) -> str:
    """Per-step cost of the first run of each stepper against the others of the same stepper."""
    by_stepper: dict = {}
    for a in sorted(attrs, key=lambda a: a["started"]):
        by_stepper.setdefault(a.get("stepper_name"), []).append(a)
    parts = []
    for stepper, runs in by_stepper.items():
        per_step = [a["wall_time"] / max(a["steps_taken"], 1) for a in runs]
        if len(per_step) > 1:
            parts.append(
                f"{stepper}: first {per_step[0] * 1e3:.3f} ms/step, median of the others "
                f"{statistics.median(per_step[1:]) * 1e3:.3f} ms/step"
            )
    return "; ".join(parts) or "too few runs to compare"


def _makespan(durations: list[float], workers: int) -> float:
    """Wall time of running ``durations`` in order on ``workers`` (each takes the next free slot)."""
    slots = [0.0] * workers
    for d in durations:
        i = slots.index(min(slots))
        slots[i] += d
    return max(slots) if slots else 0.0


def _cluster_seconds(result) -> float:
    """Seconds the dask runner took to start its cluster (from its run log)."""

    events = read_log(result.folder)
    t = {e["event"]: datetime.datetime.fromisoformat(e["time"]).timestamp() for e in reversed(events)}
    return max(t.get("backend-ready", 0.0) - t.get("sweep-start", 0.0), 0.0)


def _load() -> float:
    """The 1-minute load average (other processes competing for the cores skew every figure)."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return float("nan")


def _mb(n: float) -> str:
    return f"{n / 1e6:.2f} MB"


def _size_probe(document: dict, root: Path) -> list[str]:
    """One full-size PDE run and one ODE run of the sweep: time and bytes per run, measured."""
    # deferred, start-up: `angio-sweep bench-sweep --help` loads no pydantic
    from ..sweep.experiment import experiment_from_document

    # deferred, start-up: `angio-sweep bench-sweep --help` loads no xarray and pydantic
    from ..sweep.runner import SweepOptions, run_sweep

    doc = reduced_document(document, None, None, 1, ["mu=10", "vegf=tumour"])
    experiment = experiment_from_document(doc, root / "probe.toml", "")
    result = run_sweep(experiment, SweepOptions(out_dir=root / "probe", mode="serial", quiet=True))
    lines = []
    for attrs in _run_attrs(result):
        lines.append(
            f"  size probe  M = {attrs['param_M']:g}, {attrs['grid_shape']} to t = {attrs['time_t_end']:g}: "
            f"{attrs['wall_time']:.1f} s, {_mb(attrs['_bytes'])} on disk "
            f"({_mb(attrs['_raw_bytes'])} uncompressed, ratio {attrs['_raw_bytes'] / attrs['_bytes']:.1f})"
        )
    return lines


def main(args: argparse.Namespace) -> int:
    # deferred, start-up: `angio-sweep bench-sweep --help` loads no pydantic
    from ..sweep.experiment import experiment_from_document

    text = args.file.read_text()
    document = tomllib.loads(text)
    doc = reduced_document(document, args.grid, args.t_end, args.replicates, args.subset)
    full = experiment_from_document(document, args.file, text)
    with tempfile.TemporaryDirectory(prefix="angio-bench-") as tmp:
        root = Path(args.out) if args.out else Path(tmp)
        experiment = experiment_from_document(doc, args.file, text)
        n = len(experiment.runs)
        config = experiment.runs[0]
        reduced = (
            config.grid.shape != full.runs[0].grid.shape
            or config.time.t_end != full.runs[0].time.t_end
            or n != len(full.runs)
        )
        print(
            f"bench-sweep: {args.file.name}, {n} runs ({' x '.join(f'{a.name} {len(a.labels)}' for a in experiment.sweep.axes)}), "
            f"grid {config.grid.shape}, t_end = {config.time.t_end:g}, dt = {config.time.dt:g}, "
            f"{config.time.steps} steps per run, output every {config.output.field_interval:g} (fields) / "
            f"{config.output.cell_interval:g} (cells)"
        )
        print(
            f"  {'REDUCED' if reduced else 'full'} sweep; the paper sweep is {len(full.runs)} runs at "
            f"{full.runs[0].grid.shape} to t = {full.runs[0].time.t_end:g}"
        )

        load_before = _load()
        t_serial, serial = _timed_sweep(experiment, root / "serial", "serial", 1)
        t_dask, dask = _timed_sweep(experiment, root / "dask", "local", args.workers)
        for result, name in ((serial, "serial"), (dask, "dask")):
            bad = [o for o in result.outcomes if o.status != "completed"]
            if bad:
                print(f"  warning: {len(bad)} {name} runs did not complete, e.g. {bad[0].failure_reason}")
        s_attrs, d_attrs = _run_attrs(serial), _run_attrs(dask)
        s_compute = sum(a["wall_time"] for a in s_attrs)
        d_compute = sum(a["wall_time"] for a in d_attrs)
        print(f"  serial        {t_serial:9.2f} s total, {s_compute:9.2f} s in simulate.run")
        print(
            f"  dask x {args.workers:<5}  {t_dask:9.2f} s total, {d_compute:9.2f} s in simulate.run "
            f"(cluster start and shutdown included)"
        )
        print(f"  speed-up      {t_serial / t_dask:.2f}x on {args.workers} workers")
        print(
            f"  machine       {os.cpu_count()} cores; load average {load_before} before, {_load()} after"
            + (
                "  (other processes were busy: the timings and the speed-up understate)"
                if load_before > 0.5 * (os.cpu_count() or 1)
                else ""
            )
        )
        print(
            f"  overhead/run  serial {(t_serial - s_compute) / n:.3f} s, dask "
            f"{(t_dask * args.workers - d_compute) / n:.3f} s (workers x wall - compute, per run: includes "
            f"cluster start, idle tail and the first run's cache loading)"
        )
        s_cpu, d_cpu = (sum(a.get("cpu_time", math.nan) for a in x) for x in (s_attrs, d_attrs))
        print(
            f"  cpu           serial {s_cpu:.2f} s, dask {d_cpu:.2f} s of CPU in the computing threads "
            f"(ratio {d_cpu / s_cpu:.2f}: above 1, the workers do the same work less efficiently)"
        )
        print(f"  numba         {_first_vs_rest(s_attrs)} (serial; a recompile would cost seconds)")
        print(f"  numba (dask)  {_first_vs_rest(d_attrs)}")
        sizes = [a["_bytes"] for a in s_attrs]
        raw = [a["_raw_bytes"] for a in s_attrs]
        print(
            f"  size/run      mean {_mb(statistics.mean(sizes))} (min {_mb(min(sizes))}, max {_mb(max(sizes))}); "
            f"uncompressed {_mb(statistics.mean(raw))}; zlib 4 + shuffle, a chunk per snapshot"
        )
        if reduced and not args.size_probe:
            print("  size at the paper's grid and t: not measured (add --size-probe)")
        if reduced:
            startup = _cluster_seconds(dask)
            _extrapolate(
                full,
                (t_serial - s_compute) / n,
                max((t_dask - startup) * args.workers - d_compute, 0.0) / n,
                startup,
                args.workers,
                _measured_per_step(s_attrs, full),
            )
        if args.size_probe:
            for line in _size_probe(document, root):
                print(line)
    return 0


def _measured_per_step(s_attrs: list[dict], full) -> dict:
    """Median seconds per step by cost class, of the serial runs that ran at the full sweep's grid."""
    # deferred, start-up: `angio-sweep bench-sweep --help` loads no xarray
    from ..sweep.estimate import cost_class, per_step_by_class

    later = sorted(s_attrs, key=lambda a: a["started"])[2:]  # the first runs also load compiled code
    full_classes = {cost_class(c) for c in full.runs}
    return {k: statistics.median(v) for k, v in per_step_by_class(later).items() if k in full_classes}


def _extrapolate(
    full, serial_overhead: float, dask_overhead: float, startup: float, workers: int, measured: dict | None = None
) -> None:
    """Print the full sweep's expected times: per-step costs from a short timing run at the full size.

    A reduced grid's per-step cost does not scale to the full grid (fixed costs per step dominate small
    grids), so each cost class of the full sweep (stepper, grid, cells) is timed for
    ``estimate.PROBE_STEPS`` steps at full size, and a run's cost is that times its number of steps.
    The runner's overheads per run are the reduced sweep's (they grow a little with the file size).
    """
    # deferred, start-up: `angio-sweep bench-sweep --help` loads no xarray
    from ..sweep.estimate import PROBE_STEPS, class_text, cost_class, probe_seconds_per_step

    classes: dict = {}
    for config in full.runs:
        classes.setdefault(cost_class(config), config)
    measured = measured or {}
    per_step = {key: measured.get(key) or probe_seconds_per_step(config) for key, config in classes.items()}
    source = {
        key: "median of the runs above" if key in measured else f"a {PROBE_STEPS}-step timing run" for key in classes
    }
    durations = [per_step[cost_class(c)] * c.time.steps for c in full.runs]
    serial = sum(durations) + serial_overhead * len(durations)
    dask = _makespan([d + dask_overhead for d in durations], workers) + startup
    print(
        f"  EXTRAPOLATED to the full sweep ({len(durations)} runs): per-step cost of each kind of run at full "
        f"grid (the serial runs above if they ran at it, else a {PROBE_STEPS}-step timing run) times its steps, "
        f"plus the overheads measured above; the dask time is the makespan on {workers} idle workers:"
    )
    for key, config in classes.items():
        print(
            f"    {class_text(key)}: {per_step[key] * 1e3:.3f} ms/step ({source[key]}) -> "
            f"~{per_step[key] * config.time.steps:.1f} s per run"
        )
    print(
        f"    serial ~ {serial / 60:.1f} min, dask x {workers} ~ {dask / 60:.1f} min (speed-up ~ {serial / dask:.2f}x)"
    )
