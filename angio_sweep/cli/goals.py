"""``angio-sweep goals DIR ...``: each accuracy and cost goal of the tumour scene, met or missed, with the numbers.

Exit status: 0 every goal measured is met, 1 one is missed or cannot be checked, 2 a bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..analysis.goals import CASES, all_goals_run, apply_costs, judge_all, read_costs, read_folders, verdict_lines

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
    p.add_argument(
        "--costs",
        action="append",
        metavar="FILE",
        help="judge the cost goals from this benchmark (the JSON of `angio-sweep bench --goal-costs --json FILE`, "
        "runs timed one after the other in one process) instead of the studies' compute times, for each run it "
        "timed; also judges each grid at the other time orders and dts that a time study measured, once timed "
        "(repeatable: one file per mu)",
    )
    p.add_argument(
        "--every-run", action="store_true", help="under each goal, also list every run judged, cheapest first"
    )
    p.add_argument(
        "--chart",
        metavar="DIR",
        help="also draw each case and time's error against cost (a panel per measure, the bounds dashed) "
        "into DIR/goals-<case>-t<time>.png",
    )


def draw_charts(verdicts, folder) -> list[Path]:
    """One error-against-cost chart per case and time measured, into ``folder``."""
    from ..plotting.studies.goals import goals_figure  # deferred, start-up: loads matplotlib
    from ..plotting.studies.style import save

    paths = []
    for case, t in dict.fromkeys((v.case, v.time) for v in verdicts if v.runs):
        name = f"goals-{case.replace(' ', '').replace('=', '')}-t{t:g}.png"
        paths.append(save(goals_figure(verdicts, case, t), Path(folder) / name))
    return paths


def command(args: argparse.Namespace) -> int:
    """Run parsed ``add_arguments`` arguments."""
    try:
        tables, skipped = read_folders(args.folders)
        costs = {}
        for path in args.costs or []:
            costs.update(read_costs(path))
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INPUT
    for note in skipped:
        print(f"skipped: {note}")
    if not tables:
        print("error: no work-precision table of a goal's case in these folders", file=sys.stderr)
        return EXIT_INPUT
    verdicts = judge_all(tables)
    if args.costs:
        apply_costs(verdicts, costs)
    for line in verdict_lines(verdicts, every_run=args.every_run):
        print(line)
    if args.chart:
        for path in draw_charts(verdicts, args.chart):
            print(f"chart: {path}")
    for case in CASES:
        if any(v.case == case.name for v in verdicts):
            winner = all_goals_run(verdicts, case.name)
            print(
                f"{case.name}, every goal at once: "
                + (f"met by {winner}" if winner else "no single run measured meets them all")
            )
    return EXIT_OK if all(v.status == "met" for v in verdicts) else EXIT_MISSED
