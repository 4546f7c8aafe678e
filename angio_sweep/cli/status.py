"""``angio-sweep status``: the state of a sweep's results folder (``sweep.status``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..sweep.experiment import load_experiment
from ..sweep.folder import build_manifest, read_manifest
from ..sweep.invocation import invocation_lines
from ..sweep.status import status_lines
from .common import EXIT_OK, InputError, folder_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    folder_arguments(parser)
    parser.add_argument(
        "--verify",
        action="store_true",
        help="read every result file back whole, even those the run index has (a damage that kept "
        "a file's size and mtime), list what the index said wrongly and rebuild it from the files "
        "('run' then computes the corrupt ones again)",
    )


def command(args: argparse.Namespace) -> int:
    folder, manifest = sweep_folder(args)
    lines = status_lines(folder, manifest, reread=args.verify)
    lines[2:2] = invocation_lines(folder, manifest, read_manifest)  # after the counts: one folder per invocation
    for line in lines:
        print(line)
    return EXIT_OK


def sweep_folder(args) -> tuple[Path, dict]:
    """(folder, manifest) from a results folder or an experiment file."""
    target = args.target
    if target.is_file() and target.suffix == ".toml":
        experiment = load_experiment(target)
        return experiment.output_dir(args.out), build_manifest(experiment)
    folder = target.parent if target.is_file() else target
    try:
        return folder, read_manifest(folder)
    except (OSError, ValueError) as err:
        raise InputError(str(err)) from None
