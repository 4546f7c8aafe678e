"""``angio-sweep ship-table FOLDER``: a finished work-precision study's table as a shipped reference table.

    angio-sweep ship-table results/wp-resolved-tumour-order4-t10 [--name NAME] [--out DIR]

Writes NAME.csv and NAME.json (``analysis.workprecision.shipped``) to DIR
(default: the package's ``data/reference/``, which ``suggest`` falls back to).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..analysis.workprecision import TABLE_NAME, read_table
from ..analysis.workprecision.shipped import provenance, provenance_text, read_shipped, shipped_dir, write_shipped
from ..sweep.folder import analysis_path
from .common import EXIT_OK, InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "folder", type=Path, metavar="FOLDER", help="a work-precision study's results folder (with analysis/)"
    )
    parser.add_argument("--name", help="the shipped table's name (default: the study's name)")
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help="where to write NAME.csv and NAME.json (default: the package's)"
    )


def command(args: argparse.Namespace) -> int:
    path = analysis_path(args.folder, TABLE_NAME)
    if not path.is_file():
        raise InputError(f"{path}: no work-precision table (run the study first: angio-sweep run FILE)")
    try:
        table = read_table(path)
    except ValueError as err:
        raise InputError(str(err)) from None
    name = args.name or str(table.attrs.get("study", args.folder.name))
    csv, meta = write_shipped(table, provenance(table, args.folder), args.out or shipped_dir(), name)
    print(f"wrote {csv} and {meta.name}: {provenance_text(read_shipped(meta))}")
    return EXIT_OK
