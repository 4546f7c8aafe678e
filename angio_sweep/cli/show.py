"""``angio-sweep show``: the contents of a result file and its run status."""

from __future__ import annotations

import argparse
from contextlib import ExitStack
from pathlib import Path

from ..sweep.runfile import open_run
from .common import EXIT_OK, InputError

ATTR_WIDTH = 200  # characters of a value --attrs prints before it truncates


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE.nc", help="a result file written by 'angio-sweep run'")
    parser.add_argument(
        "--attrs",
        action="store_true",
        help=f"print every attribute of the file, name = value, one per line (values over {ATTR_WIDTH} "
        "characters are truncated, with a note)",
    )


def attribute_lines(attrs, width: int = ATTR_WIDTH) -> list[str]:
    """``name = value`` per attribute, one line each; a long or multi-line value is shortened and says so."""
    lines = []
    for name, value in attrs.items():
        text = " ".join(str(value).split())  # a multi-line value (an experiment file) on one line
        if len(text) > width:
            text = f"{text[:width]}... ({len(text)} characters, truncated)"
        lines.append(f"{name} = {text}")
    return lines


def command(args: argparse.Namespace) -> int:

    if args.file.is_dir():
        raise InputError(
            f"{args.file}: a folder, not a result file; 'angio-sweep status {args.file}' shows a "
            f"results folder, 'angio-sweep show {args.file}/<run id>.nc' one of its runs"
        )
    with ExitStack() as stack:
        try:
            ds = stack.enter_context(open_run(args.file))
        except (OSError, ValueError) as err:
            raise InputError(f"{args.file}: cannot read result file: {err}") from None
        # printing stays outside the try: a closed pipe (`| head`) is an OSError that main() handles
        if args.attrs:
            print("\n".join(attribute_lines(ds.attrs)))
            return EXIT_OK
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
    return EXIT_OK
