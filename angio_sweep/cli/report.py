"""``angio-sweep report``: a results folder as one self-contained HTML page (``report.write_report``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..report import REPORT_KINDS, REPORT_NAME, ReportError, write_report
from .common import EXIT_OK, InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "folder",
        type=Path,
        metavar="DIR",
        help=f"a results folder written by 'angio-sweep run' (the page is written to DIR/{REPORT_NAME})",
    )
    parser.add_argument(
        "--kind",
        dest="kinds",
        action="extend",
        nargs="+",
        choices=REPORT_KINDS,
        metavar="KIND",
        help=f"figure kinds of a sweep (default: all the folder supports; a study: its charts): {', '.join(REPORT_KINDS)}",
    )


def command(args: argparse.Namespace) -> int:
    try:
        path = write_report(args.folder, kinds=args.kinds)
    except ReportError as err:
        raise InputError(str(err)) from None
    print(path)
    return EXIT_OK
