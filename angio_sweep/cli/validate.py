"""``angio-sweep validate``: check an experiment file and print the runs it resolves to, without running it."""

from __future__ import annotations

import argparse

from ..config.resources import memory_lines
from ..config.schema import CONFIG_SECTIONS, RunConfig
from ..model.params import PARAMS
from ..sweep.experiment import load_experiment
from .common import EXIT_OK, experiment_file_arguments, not_a_result_file


def _section_text(data: dict) -> str:
    return ", ".join(f"{key} = {value}" for key, value in data.items() if value is not None)


def config_summary(config: RunConfig) -> str:
    """The resolved configuration, one line per section; params list only what differs from Table 1."""
    data = config.model_dump(mode="json")
    changed = {k: v for k, v in data["params"].items() if v != PARAMS[k].default}
    params = f"{_section_text(changed)} (others at defaults)" if changed else "all at defaults"
    lines = [
        f"  scene    {config.scene}, seed = {config.seed}",
        f"  params   {params}",
        f"  time     {_section_text(data['time'])} ({config.time.steps} steps)",
    ]
    lines += [
        f"  {key:<10} {_section_text(data[key])}" for key in (s for s in CONFIG_SECTIONS if s not in ("params", "time"))
    ]
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    experiment_file_arguments(parser)
    parser.add_argument("--all", action="store_true", help="print every run's config")


def command(args: argparse.Namespace) -> int:
    not_a_result_file(args.file)
    experiment = load_experiment(args.file, args.overrides, args.sweeps)
    runs = experiment.sweep.unique_runs
    n = len(runs)
    print(f"{args.file}: valid, {n} run{'s' if n != 1 else ''} -> {experiment.output_dir()}/")
    for line in axes_lines(experiment.sweep):
        print(line)
    for line in memory_lines(planned.config for planned in runs):
        print(line)
    shown = runs if args.all or n <= 3 else runs[:3]
    for i, planned in enumerate(shown, 1):
        print(
            f"run {i}/{n}  id {planned.run_id}  name {planned.config.name}"
            + (f"  {planned.label}" if planned.label else "")
        )
        print(config_summary(planned.config))
    if len(shown) < n:
        print(f"... {n - len(shown)} more (--all prints them)")
    return EXIT_OK


def _value_text(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def axes_lines(sweep) -> list[str]:
    if sweep.coordinates:  # a points design: what varies along its points
        n, distinct = len(sweep.runs), len(sweep.unique_runs)
        lines = [
            f"  {sweep.dims[0]}s: {n}"
            + (f" ({distinct} distinct runs: some points share one)" if distinct != n else "")
        ]
        for name, values in sweep.coordinates.items():
            seen = list(dict.fromkeys(map(_value_text, values)))
            lines.append(f"    {name:<8} ({len(seen)}) {' | '.join(seen[:8])}{' ...' if len(seen) > 8 else ''}")
        return lines
    lines = []
    for axis in sweep.axes:
        keys = ", ".join(axis.keys)
        labels = ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in axis.labels)
        lines.append(f"  axis {axis.name:<8} ({len(axis.labels)}) {keys}: {labels}")
    return lines
