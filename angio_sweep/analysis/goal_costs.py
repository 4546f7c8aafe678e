"""The cost goals' benchmark file: what ``angio-sweep bench --goal-costs --json`` writes and ``goals --costs`` reads.

A JSON object: ``format`` (``COSTS_FORMAT``), ``mu`` and ``t_end`` of the timed runs, the
``baseline`` row and the ``runs``, each with its grid, space ``order``, ``time_order``,
``dt``, ``wall`` and ``cpu`` seconds, its ``cost`` and what that cost is (``cost_basis``:
one thread's CPU time, or the wall time of a run on more threads), the solve settings it
ran with (``preconditioner``, ``threads``, ``guess``) and its ``ratio_to_baseline``.
"""

from __future__ import annotations

import json
from pathlib import Path

COSTS_FORMAT = "angio-sweep goal costs 1"
COST_TIME = 30.0  # the cost goals are for the run to this time


def cost_key(mu: float, space_order: int, time_order: int, grid: str, dt: float) -> tuple:
    """What identifies a run's cost across a table and a costs file."""
    return (float(mu), int(space_order), int(time_order), str(grid), round(float(dt), 12))


def read_costs(path) -> dict:
    """A costs file (``angio-sweep bench --goal-costs --json``) as cost_key -> (seconds to COST_TIME, source text).

    Where the file timed one run with several solve settings (preconditioner, threads, initial
    guess), the cheapest counts, and the text names its settings. Raises ValueError naming the
    file and the key on a file that is not one.
    """
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"{path}: cannot read a costs file ({err})") from None
    if not isinstance(data, dict) or data.get("format") != COSTS_FORMAT:
        raise ValueError(
            f"{path}: 'format' is not {COSTS_FORMAT!r} (write it with angio-sweep bench --goal-costs --json)"
        )
    out: dict = {}
    rows = ([data["baseline"]] if isinstance(data.get("baseline"), dict) else []) + list(data.get("runs", []))
    for i, row in enumerate(rows):
        try:
            key = cost_key(data["mu"], row["order"], row["time_order"], f"{row['grid']}x{row['grid']}", row["dt"])
            wall = float(row.get("cost", row["wall"])) * max(COST_TIME / float(data["t_end"]), 1.0)
            ok = row.get("status", "completed") == "completed"
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(
                f"{path}: run {i} (0: the baseline): expected grid, order, time_order, dt and wall ({err})"
            ) from None
        if not ok or (key in out and out[key][0] <= wall):
            continue
        levers = [f"{k} {row[k]}" for k in ("preconditioner", "threads", "guess") if row.get(k) is not None]
        basis = {"cpu": ", one thread's CPU time", "wall": ", wall time"}.get(row.get("cost_basis"), "")
        scaled = f", scaled from t = {float(data['t_end']):g}" if float(data["t_end"]) < COST_TIME else ""
        ratio = f", {row['ratio_to_baseline']:.2f}x its baseline" if "ratio_to_baseline" in row else ""
        settings = f" with {', '.join(levers)}" if levers else ""
        out[key] = (wall, f"benchmark {Path(path).name}{settings}{basis}{ratio}{scaled}")
    return out
