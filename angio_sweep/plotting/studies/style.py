"""What every study chart shares: figures on Agg canvases, the method styles, log-log axes, layout."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ...analysis.errors import measure_text
from ...analysis.workprecision import (
    convergence_evidence,
    evidence_text,
    rows_where,
    value_at,
)
from .._common import save as common_save

MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h")


COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22")


def _measure(table, measure: str) -> str:
    return measure_text(measure, float(table.attrs.get("vessel_threshold", 0.5)))


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path) -> Path:
    """Write a figure as PNG (the folder is created), atomically (``plotting.save``)."""
    return Path(common_save(fig, Path(path), dpi=fig.dpi, bbox_inches="tight"))


def method_styles(methods) -> dict[str, dict]:
    """One colour and marker per method, stable across a study's figures."""
    return {m: {"color": COLOURS[i % len(COLOURS)], "marker": MARKERS[i % len(MARKERS)]} for i, m in enumerate(methods)}


def _methods(table) -> list[str]:
    rows = rows_where(table, role="method")
    return list(dict.fromkeys(str(m) for m in table["method"].values[rows]))


def _grid_label(grid: str) -> str:
    n = grid.split("x")
    return f"{n[0]}²" if len(set(n)) == 1 and len(n) == 2 else grid


def _grids(table) -> list[str]:
    rows = rows_where(table, role="method")
    grids = dict.fromkeys(str(g) for g in table["grid"].values[rows])
    return sorted(grids, key=lambda g: np.prod([int(v) for v in g.split("x")]))


def _method_rows(table, method: str, grid: str | None = None) -> np.ndarray:
    rows = np.intersect1d(rows_where(table, role="method"), rows_where(table, method=method))
    if grid is not None:
        rows = np.intersect1d(rows, rows_where(table, grid=grid))
    return rows


def _finite(table, rows, name, t):
    rows = np.asarray(rows, dtype=np.int64)
    cost = value_at(table, "compute_time", rows, t)
    err = value_at(table, name, rows, t)
    ok = np.isfinite(cost) & np.isfinite(err) & (err > 0) & (cost > 0)
    return rows[ok], cost[ok], err[ok]


POINT_LABEL = "point-label"  # the gid of a point's label: placed clear of the markers (workprecision._place_labels)


def _annotate(ax, x, y, text, color):
    ax.annotate(
        text,
        (x, y),
        textcoords="offset points",
        xytext=(5, 3),
        fontsize=7.5,
        color=color,
        alpha=0.95,
        gid=POINT_LABEL,
        zorder=5,
    )


def _empty_note(ax):
    """Say so when a panel has nothing to draw (e.g. no vessel yet in the reference at this time)."""
    if not ax.get_lines():
        ax.text(
            0.5,
            0.5,
            "no finite errors here\n(failed runs, or the measure is undefined at this time)",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=9,
            color="0.4",
        )


def _tick_text(value, _pos=None) -> str:
    """'2e-04', '0.05', '3': short labels for log axes that may span less than a decade."""
    if value <= 0:
        return ""
    exponent = int(np.floor(np.log10(value)))
    return f"{value:g}" if -2 <= exponent <= 3 else f"{value / 10**exponent:g}e{exponent}"


def _decorate_loglog(ax, xlabel, ylabel):
    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0), numticks=12))
        axis.set_major_formatter(FuncFormatter(_tick_text))
        axis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(xlabel, fontsize=8.5)
    ax.set_ylabel(ylabel, fontsize=8.5)
    ax.grid(True, which="major", alpha=0.3)
    ax.grid(True, which="minor", alpha=0.1)
    ax.tick_params(labelsize=7.5)


def fill(text: str, width_in: float, fontsize: float) -> str:
    """``text`` wrapped line by line to ``width_in`` inches of ``fontsize``-pt text."""
    chars = max(20, int(width_in * 72 / (0.6 * fontsize)))
    return "\n".join(part for line in text.splitlines() for part in (textwrap.wrap(line, chars) or [""]))


def _footer(fig, lines):
    if lines:
        fig.text(
            0.01,
            0.005,
            "\n".join(lines[:15]) + ("\n..." if len(lines) > 15 else ""),
            ha="left",
            va="bottom",
            fontsize=8.5,
            family="monospace",
        )


def _layout(n_panels: int, ncols: int = 3):
    if n_panels == 4:
        ncols = 2  # 2 x 2, not 3 + 1 with two empty slots
    nrows = int(np.ceil(n_panels / ncols))
    return nrows, min(ncols, n_panels)


def _time_title(table, grid: str, measure: str, t: float, prefix: str = "time error on ") -> str:
    """Panel title: the grid, its same-grid reference, and how much that reference moves at 2 dt."""
    g = convergence_evidence(table, measure, t)["grids"].get(grid, {})
    change, smallest = g.get("dt_change", np.nan), g.get("min_time", np.nan)
    check = ""
    if np.isfinite(change) and np.isfinite(smallest) and smallest > 0:
        check = f"\nits 2 dt_ref check moves it {change:.2g} ({change / smallest:.2g} x the smallest error here)"
    return (
        f"{prefix}{_grid_label(grid)} (vs {_grid_label(grid)} at dt = {table.attrs.get('reference_dt', np.nan):g})"
        f"{check}"
    )


def _header(fig, table, measure, t, what: str, headline: str | None = None):
    ev = convergence_evidence(table, measure, t)
    h = fig.get_figheight()
    fig.suptitle(
        f"{what}: {table.attrs['scene']} scene, {_measure(table, measure)} at t = {t:g}",
        fontsize=16,
        fontweight="bold",
        y=1 - 0.08 / h,
        va="top",
    )
    top = 0.45
    if headline:
        wrapped = fill(headline, 0.8 * fig.get_figwidth(), 14)
        fig.text(0.5, 1 - top / h, wrapped, ha="center", va="top", fontsize=12.5, color="#0b4f9c", fontweight="bold")
        top += 0.24 * (1 + wrapped.count("\n")) + 0.06
    text = fill(
        f"{table.attrs['noise']}  |  reference: {table.attrs['reference']}\n{evidence_text(ev, short=True)}",
        fig.get_figwidth(),
        9,
    )
    fig.text(0.5, 1 - top / h, text, ha="center", va="top", fontsize=9, color="0.2")
    return top + 0.16 * (1 + text.count("\n"))  # inches taken from the top: the panels start below
