"""``angio-sweep show``: the contents of a result file and its run status."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..sweep.runfile import open_run
from .common import EXIT_OK, InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE.nc", help="a result file written by 'angio-sweep run'")


def command(args: argparse.Namespace) -> int:

    if args.file.is_dir():
        raise InputError(
            f"{args.file}: a folder, not a result file; 'angio-sweep status {args.file}' shows a "
            f"results folder, 'angio-sweep show {args.file}/<run id>.nc' one of its runs"
        )
    try:
        with open_run(args.file) as ds:
            print(ds)
            print()
            for key in (
                "status",
                "failure_reason",
                "failure_step",
                "failure_time",
                "wall_time",
                "steps_taken",
                "started",
                "experiment_file_path",
            ):
                if key in ds.attrs:
                    print(f"{key:<21} {ds.attrs[key]}")
    except (OSError, ValueError) as err:
        raise InputError(f"{args.file}: cannot read result file: {err}") from None
    return EXIT_OK
