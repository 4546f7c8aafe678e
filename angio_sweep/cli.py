"""The ``angio-sweep`` command.

Subcommands register themselves with ``@subcommand`` (name, one-line
description, argument setup), so later ones (plan, status, plot, bench) are a
function each. Exit codes: 0 success, 1 a run failed, 2 invalid input (a
one-line ``error: ...`` on stderr, never a traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from . import __version__
from .config import ConfigError, RunConfig
from .params import PARAMS

EXIT_OK, EXIT_RUN_FAILED, EXIT_INVALID = 0, 1, 2


class InputError(Exception):
    """Invalid user input that is not a configuration (e.g. an unreadable result file)."""


@dataclass(frozen=True)
class Subcommand:
    name: str
    description: str
    handler: Callable[[argparse.Namespace], int]
    arguments: Callable[[argparse.ArgumentParser], None]


SUBCOMMANDS: dict[str, Subcommand] = {}


def _no_arguments(parser: argparse.ArgumentParser) -> None:
    """For subcommands that take no arguments."""


def subcommand(name: str, description: str, arguments=_no_arguments):
    """Register the decorated ``handler(args) -> exit code`` as ``angio-sweep <name>``."""

    def register(handler):
        SUBCOMMANDS[name] = Subcommand(name, description, handler, arguments)
        return handler

    return register


def _experiment_file(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE", help="experiment file (TOML), e.g. experiments/quick.toml")


def _run_arguments(parser: argparse.ArgumentParser) -> None:
    _experiment_file(parser)
    parser.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: results/<experiment name>/)")
    parser.add_argument("--overwrite", action="store_true", help="run again even where a completed result exists")


def _show_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE.nc", help="a result file written by 'angio-sweep run'")


# --- summaries -----------------------------------------------------------------------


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
    lines += [f"  {key:<8} {_section_text(data[key])}" for key in
              ("grid", "vegf", "cells", "stepper", "noise", "output", "checks")]
    return "\n".join(lines)


def _outcome_line(outcome) -> str:
    line = f"{outcome.run_id}  {outcome.status:<9}  {outcome.wall_time:9.2f} s  {outcome.path}"
    if outcome.skipped:
        line += "  (already complete, skipped)"
    elif outcome.failure_reason:
        line += "  (" + " ".join(outcome.failure_reason.split()) + ")"
    return line


# --- subcommands ---------------------------------------------------------------------


@subcommand("run", "Validate an experiment file, then run each of its runs and write one netCDF file per run "
            "to results/<name>/<run id>.nc. Completed results are skipped unless --overwrite is given.",
            _run_arguments)
def _cmd_run(args: argparse.Namespace) -> int:
    from .experiment import iter_runs, load_experiment

    experiment = load_experiment(args.file)
    failed = 0
    try:
        for outcome in iter_runs(experiment, out_dir=args.out, overwrite=args.overwrite):
            print(_outcome_line(outcome), flush=True)
            failed += outcome.status != "completed"
    except OSError as err:  # an unwritable --out, a full disk: say so instead of a traceback
        raise InputError(f"cannot write results: {err}") from None
    return EXIT_RUN_FAILED if failed else EXIT_OK


@subcommand("validate", "Check an experiment file without running it: print the number of runs and each "
            "run's resolved configuration.", _experiment_file)
def _cmd_validate(args: argparse.Namespace) -> int:
    from .experiment import load_experiment
    from .storage import run_id

    experiment = load_experiment(args.file)
    n = len(experiment.runs)
    print(f"{args.file}: valid, {n} run{'s' if n != 1 else ''} -> {experiment.output_dir()}/")
    for i, config in enumerate(experiment.runs, 1):
        print(f"run {i}/{n}  id {run_id(config)}  name {config.name}")
        print(config_summary(config))
    return EXIT_OK


@subcommand("params", "List the model parameters (Table 1 and ours) with default, unit, range and meaning.")
def _cmd_params(args: argparse.Namespace) -> int:
    from .params import params_table

    print(params_table())
    return EXIT_OK


@subcommand("scenes", "List the built-in scenes (the paper's section 4) that experiment files can start from.")
def _cmd_scenes(args: argparse.Namespace) -> int:
    from .scenes import SCENES, scene_names

    width = max(map(len, scene_names()))
    for name in scene_names():
        print(f"{name:<{width}}  {SCENES[name]['description']}")
    return EXIT_OK


@subcommand("show", "Print the contents of a result file (variables, coordinates) and its run status.",
            _show_arguments)
def _cmd_show(args: argparse.Namespace) -> int:
    from .storage import open_run

    try:
        with open_run(args.file) as ds:
            print(ds)
            print()
            for key in ("status", "failure_reason", "failure_step", "failure_time", "wall_time", "steps_taken",
                        "started", "experiment_file_path"):
                if key in ds.attrs:
                    print(f"{key:<21} {ds.attrs[key]}")
    except (OSError, ValueError) as err:
        raise InputError(f"{args.file}: cannot read result file: {err}") from None
    return EXIT_OK


# --- entry point ---------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="angio-sweep",
        description="Simulate a multicellular model of angiogenesis (cells + Cahn-Hilliard fibronectin) "
                    "from TOML experiment files.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in SUBCOMMANDS.values():
        sub = commands.add_parser(command.name, help=command.description, description=command.description)
        command.arguments(sub)
        sub.set_defaults(handler=command.handler)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``angio-sweep`` with ``argv`` (default: the command line) and return the exit code."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exit_:  # --help, --version, usage errors: argparse has printed its message
        return exit_.code if isinstance(exit_.code, int) else EXIT_INVALID
    try:
        return args.handler(args)
    except (ConfigError, InputError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into a reader that stopped early, e.g. `| head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when Python flushes
        return 141


if __name__ == "__main__":
    sys.exit(main())
