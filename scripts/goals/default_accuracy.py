"""How far each grid and dt is from the default-accuracy goal: error against cost, with the goal drawn in.

python scripts/goals/default_accuracy.py [--mu10 DIR] [--mu100 DIR] [--out PNG]

DIR is the results folder of experiments/wp-resolved-tumour.toml (mu = 10,
default results/wp-resolved-tumour) and of wp-resolved-tumour-mu100.toml
(mu = 100); a folder whose table (analysis/workprecision.nc) is missing is
skipped. The goal (per run, against the resolved 1000 x 1000 reference at
t = 10 and t = 30, noise off, <= 15 s a run):

    mu = 10:  f max <= 5e-3, f RMS where degraded <= 1e-3, vessel area (f < 0.9) within 2 %, cells <= 0.02
    mu = 100: vessel area (f < 0.5) within 2 %, f RMS where degraded <= 1e-2, cells <= 0.05

For each measure and time it prints the reference's own error (the study's dt
check plus its spatial estimate: a goal below it cannot be checked against this
reference), the cheapest run whose error plus that own error meets the goal, the
run within 15 s nearest to it, and, where no run meets it, the grid that the order
measured on the two finest grids (at the finest dt) says would meet it, with the
cost that the measured growth of cost with the grid says it would take (both
extrapolations, marked as such). The figure has one panel per case, time and
measure: error against the run's cost (the table's compute_time to the run's end,
t = 30: wall-clock time of the stepping loop, one thread when the study ran
serially), a line per grid through its dts, the goal as a shaded corner.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from angio_sweep.analysis.errors import measure_text
from angio_sweep.analysis.workprecision import (
    TABLE_NAME,
    reference_error,
    reference_relative_order,
    rows_where,
    value_at,
)

COST_GOAL = 15.0  # s a run
TIMES = (10.0, 30.0)
GOALS = {
    "mu = 10": {"field_max": 5e-3, "field_l2_degraded": 1e-3, "vessel_area": 0.02, "cells_rms": 0.02},
    "mu = 100": {"vessel_area": 0.02, "field_l2_degraded": 1e-2, "cells_rms": 0.05},
}
DT_MARKERS = {0.002: "o", 0.004: "s", 0.008: "^"}
GRID_COLOURS = {"128x128": "#9467bd", "256x256": "#1f77b4", "384x384": "#2ca02c", "512x512": "#d62728"}


def _method_rows(table):
    return rows_where(table, role="method")


def _errors(table, measure, rows, t):
    return np.abs(value_at(table, measure, rows, t))


def _run_cost(table, rows):
    """Compute time of the whole run (to its last time): the cost goal is per run, whatever time is measured."""
    return value_at(table, "compute_time", rows, float(table["time"].values[-1]))


def _extrapolate(table, measure, t, goal):
    """(dt, order in dx, N that meets goal, its cost) from the two finest grids at the finest dt, or None.

    Their errors are against the reference, C (dx^p - dx_ref^p): p from their ratio
    (``reference_relative_order``), then the true error C dx^p is set to the goal. The
    cost grows with N as the two runs' costs do.
    """
    methods = _method_rows(table)
    finest_dt = float(table["dt"].values[methods].min())
    rows = [r for r in methods if math.isclose(table["dt"].values[r], finest_dt)]
    rows = sorted(rows, key=lambda r: table["points"].values[r])[-2:]
    if len(rows) < 2:
        return None
    e = _errors(table, measure, rows, t)
    c = _run_cost(table, rows)
    n = np.sqrt(table["points"].values[rows].astype(float))
    n_ref = math.sqrt(float(table.attrs["reference_points"]))
    order = reference_relative_order(n_ref / n[0], n_ref / n[1], e[0] / e[1]) if e[1] > 0 else np.nan
    if not np.isfinite(order):
        return None
    scale = e[1] / ((1.0 / n[1]) ** order - (1.0 / n_ref) ** order)  # C, with dx in units of the domain / N
    n_goal = (scale / goal) ** (1.0 / order)
    growth = math.log(c[1] / c[0]) / math.log(n[1] / n[0])
    return finest_dt, order, n_goal, c[1] * (n_goal / n[1]) ** growth


def assess(table, measure, t, goal) -> dict:
    """One goal at one time: the runs' errors and costs, the reference's own error, which runs meet it
    (error plus that own error), and the extrapolation where none does (else None)."""
    rows = _method_rows(table)
    own, _ = reference_error(table, measure, t)
    own = abs(own) if np.isfinite(own) else 0.0
    err = _errors(table, measure, rows, t)
    meets = np.flatnonzero(err + own <= goal)
    return {
        "rows": rows,
        "own": own,
        "err": err,
        "cost": _run_cost(table, rows),
        "meets": meets,
        "extrapolated": None if meets.size else _extrapolate(table, measure, t, goal),
    }


def _measure(table, measure):
    return measure_text(measure, float(table.attrs.get("vessel_threshold", 0.5)))


def _label(table, r):
    return f"{table['grid'].values[r].split('x')[0]}², dt {table['dt'].values[r]:g}"


def report(case: str, table) -> list[tuple]:
    """Print the case's lines; return the panels to draw: (case, t, measure, goal, assessment)."""
    panels = []
    print(f"\n{case} ({table.attrs['study']}), goal per run <= {COST_GOAL:g} s:")
    for t in TIMES:
        for measure, goal in GOALS[case].items():
            a = assess(table, measure, t, goal)
            rows, own, err, cost, meets = a["rows"], a["own"], a["err"], a["cost"], a["meets"]
            line = f"  t = {t:g}, {_measure(table, measure)} <= {goal:g} (reference's own error {own:.2g}"
            line += ", above the goal: not checkable here)" if own >= goal else ")"
            print(line)
            if meets.size:
                best = meets[np.argmin(cost[meets])]
                print(f"    cheapest meeting it: {_label(table, rows[best])}, {err[best]:.2g}, {cost[best]:.3g} s")
            else:
                print("    no run meets it")
            within = np.flatnonzero(cost <= COST_GOAL)
            if within.size:
                near = within[np.argmin(err[within])]
                print(
                    f"    nearest within {COST_GOAL:g} s: {_label(table, rows[near])}, {err[near]:.2g} "
                    f"({err[near] / goal:.2g} x the goal), {cost[near]:.3g} s"
                )
            if a["extrapolated"] is not None:
                dt, order, n_goal, c_goal = a["extrapolated"]
                print(
                    f"    EXTRAPOLATED at dt {dt:g}: order {order:.2g} in dx -> about {n_goal:.0f}² meets it, "
                    f"at about {c_goal:.2g} s ({c_goal / COST_GOAL:.2g} x the cost goal)"
                )
            panels.append((case, t, measure, goal, a))
    return panels


def _panel(ax, table, t, measure, goal, a):
    rows, own, err, cost = a["rows"], a["own"], a["err"], a["cost"]
    ok = np.isfinite(err) & np.isfinite(cost) & (err > 0)
    ax.set_xscale("log")
    ax.set_yscale("log")
    for grid, colour in GRID_COLOURS.items():  # one line per grid through its dts, the grid named once
        mine = [k for k in np.flatnonzero(ok) if table["grid"].values[rows[k]] == grid]
        if not mine:
            continue
        mine.sort(key=lambda k: cost[k])
        ax.plot(cost[mine], err[mine], "-", color=colour, lw=0.8, alpha=0.6)
        for k in mine:
            ax.plot(cost[k], err[k], DT_MARKERS.get(float(table["dt"].values[rows[k]]), "o"), color=colour, ms=5)
        ax.annotate(
            f"{grid.split('x')[0]}²",
            (cost[mine[0]], err[mine[0]]),
            textcoords="offset points",
            xytext=(-4, 5),
            fontsize=7,
            color=colour,
            ha="right",
        )
    lo_x = 0.5 * cost[ok].min()
    hi_x = 2.0 * max(cost[ok].max(), COST_GOAL)
    if a["extrapolated"] is not None:
        _, _, n_goal, c_goal = a["extrapolated"]
        hi_x = max(hi_x, 2.0 * c_goal)
        ax.plot(c_goal, goal, "*", mfc="none", color="k", ms=9)
        ax.annotate(
            f"~{n_goal:.0f}² (extrapolated)",
            (c_goal, goal),
            textcoords="offset points",
            xytext=(-4, -10),
            fontsize=6,
            ha="right",
        )
    lo_y = 0.3 * min(err[ok].min(), goal, own if own > 0 else goal)
    hi_y = 3.0 * max(err[ok].max(), goal)
    ax.fill_between([lo_x, COST_GOAL], lo_y, goal, color="#2ca02c", alpha=0.12, lw=0)
    ax.axhline(goal, color="#2ca02c", lw=1, ls="--")
    ax.axvline(COST_GOAL, color="#2ca02c", lw=1, ls="--")
    if own > 0:
        ax.axhline(own, color="#7f7f7f", lw=0.8, ls=":")
        ax.annotate(
            "reference's own error", (lo_x, own), textcoords="offset points", xytext=(2, 2), fontsize=6, color="#555555"
        )
    ax.set_xlim(lo_x, hi_x)
    ax.set_ylim(lo_y, hi_y)
    unchecked = "\nthe goal is below the reference's own error" if own >= goal else ""
    ax.set_title(
        f"{_measure(table, measure)}, t = {t:g}\ngoal <= {goal:g} in <= {COST_GOAL:g} s (shaded){unchecked}", fontsize=8
    )
    ax.set_xlabel(f"compute time of the run (to t = {float(table['time'].values[-1]):g}) [s]", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.grid(True, which="both", alpha=0.25)


def _legend(ax):
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], ls="", marker=m, color="#444444", label=f"dt {dt:g}") for dt, m in DT_MARKERS.items()]
    handles.append(
        Line2D(
            [],
            [],
            ls="",
            marker="*",
            mfc="none",
            color="k",
            ms=9,
            label="grid meeting the goal at the finest dt\n(extrapolated from the two finest grids)",
        )
    )
    ax.legend(handles=handles, fontsize=6, loc="upper right")


def figure(panels, tables) -> Figure:
    cols = max(len(GOALS[c]) for c in tables)
    n_rows = len(tables) * len(TIMES)
    fig = Figure(figsize=(3.3 * cols, 3.0 * n_rows + 0.8), layout="constrained")
    FigureCanvasAgg(fig)
    fig.suptitle(
        "Default-accuracy goal: error against the 1000 x 1000 reference and compute time of each grid "
        "and dt (tumour scene, M = 1, noise off)",
        fontsize=10,
    )
    axes = fig.subplots(n_rows, cols, squeeze=False)
    k_row = {}
    for case, t, measure, goal, a in panels:
        row = list(tables).index(case) * len(TIMES) + TIMES.index(t)
        col = k_row.get(row, 0)
        k_row[row] = col + 1
        _panel(axes[row, col], tables[case], t, measure, goal, a)
        axes[row, col].set_ylabel(f"{case}: error", fontsize=7)
    _legend(axes[0, 0])
    for row in range(n_rows):
        for col in range(k_row.get(row, 0), cols):
            axes[row, col].set_visible(False)
    return fig


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mu10", type=Path, default=Path("results/wp-resolved-tumour"))
    parser.add_argument("--mu100", type=Path, default=Path("results/wp-resolved-tumour-mu100"))
    parser.add_argument("--out", type=Path, help="write the figure here (PNG)")
    args = parser.parse_args()
    tables, panels = {}, []
    for case, folder in (("mu = 10", args.mu10), ("mu = 100", args.mu100)):
        path = folder / "analysis" / TABLE_NAME
        if not path.exists():
            print(f"{case}: no table at {path} (run its study first); skipped")
            continue
        tables[case] = xr.load_dataset(path)
        panels += report(case, tables[case])
    if not tables:
        return 1
    if args.out:
        fig = figure(panels, tables)
        fig.savefig(args.out, dpi=110)
        print(f"\nfigure: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
