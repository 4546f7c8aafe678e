"""Stability maps: per method, stable runs and failures by kind on the (dx, dt) map, with the explicit limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ...analysis.stability import limit_curve
from ...config.steppers import LIMITED_SOLVERS
from .style import _decorate_loglog, _grid_label, _layout, _new_figure, save

OUTCOME_STYLE = {  # stability outcome: marker, colour, filled
    "stable": ("o", "#2ca02c", True),
    "non-finite": ("X", "#d62728", True),
    "band": ("^", "#ff7f0e", True),
    "energy": ("s", "#9467bd", True),
    "no convergence": ("D", "#7f7f7f", True),
    "budget": ("P", "#000000", False),
    "error": ("*", "#8c564b", True),
    "missing": ("o", "#cccccc", False),
}


def _limits(table, dx, solver: str = "euler") -> np.ndarray:
    a = table.attrs
    return limit_curve(dx, float(a["param_D"]), float(a["param_M"]), float(a["param_mu"]), int(a.get("dim", 2)), solver)


def _grid_names(ax, table, rows):
    """The grid of each dx column, written above the panel (dx alone hides the cost)."""
    columns = dict(zip(table["dx"].values[rows].astype(float), table["grid"].values[rows].astype(str)))
    transform = ax.get_xaxis_transform()
    for dx, grid in columns.items():
        ax.text(dx, 1.01, _grid_label(grid), transform=transform, ha="center", va="bottom", fontsize=6.5, color="0.35")


def stability_figure(table) -> Figure:
    """Per method: stable / failed (by kind) on the (dx, dt) map, explicit Euler's limit as a line."""
    methods = list(dict.fromkeys(str(m) for m in table["method"].values))
    nrows, ncols = _layout(len(methods), 4)
    fig = _new_figure(4.4 * ncols, 3.9 * nrows + 1.75)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    dx_all = table["dx"].values.astype(float)
    dx_line = np.geomspace(dx_all.min() / 1.3, dx_all.max() * 1.3, 100)
    euler = _limits(table, dx_line)
    for ax, method in zip(axes, methods):
        rows = np.flatnonzero(table["method"].values == method)
        for kind, (marker, colour, filled) in OUTCOME_STYLE.items():
            sel = rows[
                np.where(
                    table["stable"].values[rows].astype(bool), "stable", table["failure_kind"].values[rows].astype(str)
                )
                == kind
            ]
            if sel.size == 0:
                continue
            ax.scatter(
                table["dx"].values[sel],
                table["field_dt"].values[sel],
                marker=marker,
                s=46,
                c=colour if filled else "none",
                edgecolors=colour,
                linewidths=1.2,
                zorder=3,
            )
            if kind != "stable":
                for i in sel:
                    ax.annotate(
                        str(int(table["failure_step"].values[i])),
                        (table["dx"].values[i], table["field_dt"].values[i]),
                        textcoords="offset points",
                        xytext=(5, -3),
                        fontsize=6,
                        color=colour,
                    )
        ax.plot(dx_line, euler, color="k", lw=1.2)
        solver = str(table["solver"].values[rows[0]])
        if solver in LIMITED_SOLVERS and solver not in ("euler", "crank-nicolson"):  # CN's line is Euler's
            ax.plot(dx_line, _limits(table, dx_line, solver), color="k", lw=1.0, ls="--")
        _decorate_loglog(ax, "dx", "field dt")
        ax.set_title(method, fontsize=9, pad=14)
        _grid_names(ax, table, rows)
    for ax in axes[len(methods) :]:
        ax.set_visible(False)
    handles = [
        Line2D(
            [], [], ls="none", marker=m, markersize=7, markerfacecolor=c if f else "none", markeredgecolor=c, label=k
        )
        for k, (m, c, f) in OUTCOME_STYLE.items()
        if k != "missing"
    ]
    handles.append(Line2D([], [], color="k", lw=1.2, label="explicit Euler limit at H = 1"))
    handles.append(
        Line2D(
            [],
            [],
            color="k",
            lw=1.0,
            ls="--",
            label="the solver's own limit at H = 1 (RK4, AB2; implicit Euler's fixed point)",
        )
    )
    h = fig.get_figheight()  # the heading is laid out in inches: it must not depend on the number of rows
    fig.legend(
        handles=handles, loc="upper center", bbox_to_anchor=(0.5, 1 - 0.62 / h), ncol=5, fontsize=8, frameon=False
    )
    fig.suptitle(
        f"Stability maps: {table.attrs['scene']} scene, {int(table.attrs['steps'])} steps per point",
        fontsize=12,
        fontweight="bold",
        y=1 - 0.06 / h,
    )
    fig.text(
        0.5,
        1 - 0.38 / h,
        f"{table.attrs['noise']}  |  checks: {table.attrs['checks']}  |  number: step at "
        f"which the failure was detected",
        ha="center",
        va="top",
        fontsize=8,
    )
    fig.subplots_adjust(top=1 - 1.75 / h, hspace=0.45, wspace=0.3)
    return fig


def chart_stability(table, out_dir) -> list[Path]:
    return [save(stability_figure(table), Path(out_dir) / "stability_map.png")]
