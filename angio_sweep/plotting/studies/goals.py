"""The goals' chart: each run's total error against its cost, a panel per measure, with the bounds drawn.

One figure per case and time (``angio-sweep goals DIR... --chart DIR``): a point per run
that ``analysis.goals`` judged and whose cost is known, its colour by space and time order,
its marker by grid, and a line per method family through its grids. The error bound is
the horizontal dashed line, the cost goal the vertical one: a point in the lower left
box meets that goal.
"""

from __future__ import annotations

import json

import numpy as np
from matplotlib.figure import Figure

from ...analysis.errors import measure_text
from .style import COLOURS, MARKERS, _decorate_loglog, _grid_label, _new_figure

BOUND_STYLE = {"color": "0.25", "linestyle": "--", "linewidth": 1.0}


def _family(run) -> str:
    stepper = json.loads(run.key[0])
    return f"order {stepper.get('space_order', 2)} in space, {stepper.get('time_order', 1)} in time, dt {run.key[2]:g}"


def _grid_size(grid: str) -> int:
    return int(np.prod([int(v) for v in grid.split("x")]))


def goals_figure(verdicts, case: str, t: float) -> Figure:
    """The chart of ``case`` at ``t`` from its verdicts (``analysis.goals.judge_all``, costs applied)."""
    mine = [v for v in verdicts if v.case == case and v.time == t and v.runs]
    ncols = 2 if len(mine) > 2 else max(len(mine), 1)
    nrows = -(-max(len(mine), 1) // ncols)
    fig = _new_figure(4.6 * ncols, 3.6 * nrows + 1.0)
    drawn = [r for v in mine for r in v.runs if np.isfinite(r.cost) and r.total > 0]
    families = sorted({_family(r) for r in drawn})
    grids = sorted({r.key[1] for r in drawn}, key=_grid_size)
    colour = {f: COLOURS[i % len(COLOURS)] for i, f in enumerate(families)}
    marker = {g: MARKERS[i % len(MARKERS)] for i, g in enumerate(grids)}
    for k, v in enumerate(mine):
        ax = fig.add_subplot(nrows, ncols, k + 1)
        runs = {}
        for r in v.runs:  # one point per run: a run judged from two tables keeps the first
            if np.isfinite(r.cost) and r.total > 0:
                runs.setdefault((_family(r), r.key[1]), r)
        for family in families:
            line = sorted((r for (f, _), r in runs.items() if f == family), key=lambda r: _grid_size(r.key[1]))
            if not line:
                continue
            ax.plot([r.cost for r in line], [r.total for r in line], color=colour[family], linewidth=0.8, alpha=0.6)
            for r in line:
                ax.plot(r.cost, r.total, marker[r.key[1]], color=colour[family], markersize=6, linestyle="none")
        ax.axhline(v.bound, **BOUND_STYLE)
        ax.axvline(v.cost_bound, **BOUND_STYLE)
        ax.set_title(f"{measure_text(v.measure, v.threshold)}\nbound {v.bound:g}: {v.status}", fontsize=8.5)
        _decorate_loglog(ax, "cost of the run to t = 30 (s)", "total error (space + time + references' own)")
    handles = [fig.axes[0].plot([], [], "-", color=colour[f], label=f)[0] for f in families if fig.axes] + [
        fig.axes[0].plot([], [], marker[g], color="0.3", linestyle="none", label=_grid_label(g))[0] for g in grids
    ]
    rows_of_legend = -(-len(handles) // 3)
    legend_share = min(0.3, 0.035 * rows_of_legend * 4.6 / fig.get_figheight() * 1.6)
    if handles:
        fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=7.5, frameon=False, bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(f"tumour scene, {case}, at t = {t:g}: error against cost (dashed: the goal's bounds)", fontsize=10)
    fig.tight_layout(rect=(0, legend_share, 1, 0.96))
    return fig
