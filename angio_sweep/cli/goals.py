"""``angio-sweep goals DIR ...``: each accuracy and cost goal of the tumour scene, met or missed, with the numbers.

Exit status: 0 every goal measured is met, 1 one is missed or cannot be checked, 2 a bad input.
"""

from __future__ import annotations

import argparse
import sys

from ..analysis.goals import CASES, all_goals_run, judge_all, read_folders, verdict_lines

EXIT_OK, EXIT_MISSED, EXIT_INPUT = 0, 1, 2


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``angio-sweep goals``."""
    p.add_argument(
        "folders",
        nargs="+",
        metavar="DIR",
        help="results folders of work-precision studies of the tumour scene (each with analysis/workprecision.nc): "
        "space studies (coarser grids at the reference's dt) and time studies (the reference's grid at larger dts)",
    )


def command(args: argparse.Namespace) -> int:
    """Run parsed ``add_arguments`` arguments."""
    try:
        tables, skipped = read_folders(args.folders)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INPUT
    for note in skipped:
        print(f"skipped: {note}")
    if not tables:
        print("error: no work-precision table of a goal's case in these folders", file=sys.stderr)
        return EXIT_INPUT
    verdicts = judge_all(tables)
    for line in verdict_lines(verdicts):
        print(line)
    for case in CASES:
        if any(v.case == case.name for v in verdicts):
            winner = all_goals_run(verdicts, case.name)
            print(
                f"{case.name}, every goal at once: "
                + (f"met by {winner}" if winner else "no single run measured meets them all")
            )
    return EXIT_OK if all(v.status == "met" for v in verdicts) else EXIT_MISSED
