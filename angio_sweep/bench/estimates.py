"""Cost estimates against the runs: ``angio-sweep bench-estimate [FILE ...] [--t-end T]``.

For each experiment file (default: the shipped quick study and a short copy of
the paper sweep), in a fresh folder: the estimate ``plan`` would print (timing
runs per cost class, ``sweep.estimate``), then the sweep run serially, then per
cost class and in all the estimated seconds beside the CPU time the runs'
steps took (``compute_cpu_time``: no set-up, no compilation) and their ratio.
``--t-end`` runs a shorter copy (``--set time.t_end=T``). Not a timed test:
the figures depend on the machine and its load; both sides are CPU time of
this process, so other load moves them together.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

DEFAULT_FILES = (("experiments/wp-quick.toml", None), ("experiments/paper-sweep.toml", 1.0))
WITHIN = 0.30  # the goal: every estimate within 30 % of the runs' CPU time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "files",
        nargs="*",
        type=Path,
        metavar="FILE",
        help="experiment files (default: experiments/wp-quick.toml, and experiments/paper-sweep.toml to t = 1)",
    )
    parser.add_argument(
        "--t-end", type=float, default=None, metavar="T", help="run each file to this time instead (--set time.t_end=T)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="where the runs go (default: a temporary folder, removed at the end)",
    )


def bench_file(path: Path, t_end: float | None, out: Path) -> dict:
    """Estimate, run and compare one experiment file; returns the per-class rows and the totals."""
    # deferred, start-up: `angio-sweep bench-estimate --help` loads no xarray
    from ..sweep.estimate import class_text, cost_class, estimate_sweep

    # deferred, start-up: `angio-sweep bench-estimate --help` loads no pydantic
    from ..sweep.experiment import load_experiment

    # deferred, start-up: `angio-sweep bench-estimate --help` loads no xarray
    from ..sweep.runfile import read_status, run_path

    # deferred, start-up: `angio-sweep bench-estimate --help` loads no xarray and pydantic
    from ..sweep.runner import SweepOptions, run_sweep

    overrides = [f"time.t_end={t_end!r}"] if t_end is not None else []
    experiment = load_experiment(path, overrides)
    folder = out / experiment.name
    runs = experiment.sweep.unique_runs
    started = time.perf_counter()
    estimate = estimate_sweep(folder, runs, runs)
    probing = time.perf_counter() - started
    run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True))
    classes: dict[tuple, list[float]] = {}
    for planned in runs:
        status = read_status(run_path(folder, planned.run_id)) or {}
        measured = float(status.get("compute_cpu_time", math.nan))
        row = classes.setdefault(cost_class(planned.config), [0.0, 0.0, 0])
        row[0] += estimate.per_run.get(planned.run_id, math.nan)
        row[1] += measured
        row[2] += 1
    rows = [(class_text(key), n, est, got) for key, (est, got, n) in classes.items()]
    return {
        "name": experiment.name,
        "t_end": t_end,
        "rows": rows,
        "probing": probing,
        "estimated": sum(r[2] for r in rows),
        "measured": sum(r[3] for r in rows),
    }


def report(result: dict) -> str:
    rows = result["rows"]
    ratios = [est / got for _, _, est, got in rows if got > 0]
    within = sum(abs(r - 1) <= WITHIN for r in ratios)
    title = result["name"] + (f" (to t = {result['t_end']:g})" if result["t_end"] is not None else "")
    lines = [
        f"{title}: estimated {result['estimated']:.3g} s, measured {result['measured']:.3g} s of CPU, "
        f"ratio {result['estimated'] / result['measured']:.2f}; {within} of {len(ratios)} cost classes within "
        f"{WITHIN:.0%}; timing runs took {result['probing']:.3g} s"
    ]
    for text, n, est, got in sorted(rows, key=lambda r: -r[3]):
        lines.append(
            f"  {est / got if got > 0 else math.nan:5.2f}  {est:8.3g} s est. {got:8.3g} s CPU  {n:>3} x  {text}"
        )
    return "\n".join(lines)


def command(args: argparse.Namespace) -> int:
    files = [(f, args.t_end) for f in args.files] or [
        (Path(f), t if args.t_end is None else args.t_end) for f, t in DEFAULT_FILES
    ]
    with tempfile.TemporaryDirectory(prefix="bench-estimate-") as tmp:
        out = args.out or Path(tmp)
        for path, t_end in files:
            print(report(bench_file(path, t_end, out)), flush=True)
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m angio_sweep.bench.estimates", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return command(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
