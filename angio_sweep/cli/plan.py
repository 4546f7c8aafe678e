"""``angio-sweep plan``: what running an experiment file would do: its runs, their state, the estimated cost."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..sweep.estimate import estimate_sweep
from ..sweep.experiment import load_experiment
from ..sweep.status import sweep_states
from .common import EXIT_OK, experiment_file_arguments, not_a_result_file
from .validate import axes_lines


def add_arguments(parser: argparse.ArgumentParser) -> None:
    experiment_file_arguments(parser)
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output folder (default: results/<experiment name>/, or results/<name>+<overrides>/ with --set or --sweep)",
    )
    parser.add_argument(
        "--no-timing",
        action="store_true",
        help="estimate only from earlier results in the folder, without a short timing run",
    )
    parser.add_argument("--runs", action="store_true", help="list every run with its coordinates and state")


def command(args: argparse.Namespace) -> int:
    not_a_result_file(args.file)
    experiment = load_experiment(args.file, args.overrides, args.sweeps)
    folder = experiment.output_dir(args.out)
    sweep = experiment.sweep
    runs = sweep.unique_runs
    states = sweep_states(folder, runs)
    counts: dict[str, int] = {}
    for state in states.values():
        counts[state["state"]] = counts.get(state["state"], 0) + 1
    print(f"{args.file}: {len(runs)} run{'s' * (len(runs) != 1)} -> {folder}/")
    for line in axes_lines(sweep):
        print(line)
    print("  results: " + ", ".join(f"{counts.get(k, 0)} {k}" for k in ("completed", "failed", "running", "missing")))
    if args.runs:
        for planned in runs:
            print(f"  {planned.run_id}  {states[planned.run_id]['state']:<9}  {planned.label or '-'}")
    todo = [p for p in runs if states[p.run_id]["state"] in ("missing",)]
    estimate = estimate_sweep(folder, runs, todo, probe=not args.no_timing)
    for line in estimate.lines():
        print(line)
    return EXIT_OK
