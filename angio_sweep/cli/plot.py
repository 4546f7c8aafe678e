"""``angio-sweep plot``: the figures of result folders (``plotting.plot_folder``), a study folder's charts."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..analysis.selection import parse_selections
from ..plotting.folder import KINDS, draw_job, prepare_job
from ..plotting.job import DEFAULT_METRICS, FIGURES, SMALL_SWEEP
from ..sweep.folder import MANIFEST
from .common import InputError, writes_into

EXIT_OK, EXIT_INVALID = 0, 2


DESCRIPTION = "Draw the figures of result folders (failed runs are marked)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``angio-sweep plot`` (for a CLI's subcommand parser; ``command`` runs them)."""
    parser.add_argument(
        "dirs",
        type=Path,
        nargs="+",
        metavar="DIR",
        help="results folder(s), each drawn into its own figures/ (a study folder: its charts)",
    )
    parser.add_argument("--out", type=Path, metavar="FIGDIR", help="output folder (default: <DIR>/figures/)")
    parser.add_argument(
        "--kind",
        dest="kinds",
        action="extend",
        nargs="+",
        choices=KINDS,
        metavar="KIND",
        help=f"figure kinds (default: all the folder supports): {', '.join(KINDS)}",
    )
    parser.add_argument(
        "--rows",
        metavar="DIM",
        help="facet rows (default: mu) and the colours of the metric plots (default: the second "
        "swept parameter, M in a mu x M sweep)",
    )
    parser.add_argument(
        "--cols",
        metavar="DIM",
        help="facet columns (default: M) and the x axis of the metric plots (default: the first "
        "swept parameter, mu in a mu x M sweep)",
    )
    parser.add_argument(
        "--metric",
        dest="metrics",
        action="extend",
        nargs="+",
        metavar="NAME",
        help=f"metrics to plot (default: {', '.join(DEFAULT_METRICS)})",
    )
    parser.add_argument(
        "--run",
        dest="runs",
        action="extend",
        nargs="+",
        metavar="ID",
        help="run ids (file names without .nc) for the per-run kinds, or 'all' "
        f"(default: every run of a sweep of up to {SMALL_SWEEP} runs, else the first completed)",
    )
    parser.add_argument(
        "--time",
        dest="times",
        type=float,
        nargs="+",
        metavar="T",
        help="snapshot times; the last is also the time of facets, metric plots and Figs 11-13 "
        "(default: spread over the run; the last saved; t = 30 for Figs 11-13 if saved). A time "
        "that is not saved is drawn at the nearest saved one, with a warning",
    )

    parser.add_argument(
        "--sel",
        dest="selections",
        action="append",
        default=[],
        metavar="DIM=LABEL",
        help="draw the runs at one label of a sweep dim, e.g. --sel vegf=tumour --sel M=1 (repeatable; "
        "that dim is dropped from facets and metric plots; DIM may be the axis's key, params.M)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="angio-sweep plot", description=DESCRIPTION)
    add_arguments(parser)
    return parser


def _study_charts(folder: Path) -> list[Path] | None:
    """A study folder's charts from its table (built from its runs if it has none yet); None for a sweep."""
    # deferred, start-up: the study tables load SALib and the work-precision code; only study folders need them
    from ..analysis import study_tables

    # deferred, start-up: the study charts load numba and pydantic; only study folders need them
    from ..plotting.studies import study_charts

    if not (folder / MANIFEST).is_file():
        return None
    study = study_tables.study_of_folder(folder)
    if study is None:
        return None
    return study_charts(study, study_tables.read_or_tabulate(study, folder), folder)


def command(args: argparse.Namespace) -> int:
    """Run parsed ``add_arguments`` arguments: 0 when the figures are written, 2 for invalid input."""
    try:
        return _draw(args)
    except InputError as err:  # a write that failed: one line naming the folder
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID


def _draw(args: argparse.Namespace) -> int:
    jobs = []
    try:
        for folder in args.dirs:
            with writes_into(args.out or Path(folder) / FIGURES, "figures"):
                charts = _study_charts(Path(folder)) if folder.is_dir() else None
            if charts is not None:
                jobs.append(charts)
                continue
            selections = parse_selections(args.selections)
            jobs.append(
                prepare_job(
                    folder, args.kinds, args.out, args.rows, args.cols, args.metrics, args.runs, args.times, selections
                )
            )
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    for job in jobs:
        if isinstance(job, list):
            print("\n".join(map(str, job)))
            continue
        with writes_into(job[0].out, "figures"):
            done = draw_job(*job)
        for note in done.warnings:
            print(f"warning: {note}", file=sys.stderr)
        for path in done.written:
            print(path)
        for note in done.skipped:
            print(f"skipped {note}", file=sys.stderr)
    return EXIT_OK


def plot_main(argv=None) -> int:
    """``angio-sweep plot``: 0 when the figures are written, 2 for invalid input (one line on stderr)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # --help, or a usage error argparse has already reported
        return int(stop.code or 0)
    return command(args)
