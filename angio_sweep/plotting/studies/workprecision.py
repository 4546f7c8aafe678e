"""The work-precision chart of a study, from its results table alone (matplotlib, Agg canvas, no pyplot state).

- ``workprecision_figure``: error against compute time on log-log axes, in the
  style of DifferentialEquations.jl's work-precision diagrams. One panel per
  grid with the time-discretisation error (against the same-grid reference),
  one line per method through its dt refinements, points labelled with dt and
  grid; a last panel with the total error against the study's reference, one
  line per method through its cheapest points over all grids and dts (its
  Pareto front). The subtitle says which noise the runs used and how converged
  the reference is; failed and capped runs are listed under the chart.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ...analysis.workprecision import (
    charted_total,
    pareto_front,
    reference_error,
    rows_where,
)
from .headline import _is_stock, _mark_headline, headline_ratio, headline_text, total_headline_text
from .orders import dt_order_figure, dx_order_figure
from .style import (
    POINT_LABEL,
    _annotate,
    _decorate_loglog,
    _empty_note,
    _finite,
    _footer,
    _grid_label,
    _grids,
    _header,
    _layout,
    _measure,
    _method_rows,
    _methods,
    _new_figure,
    _time_title,
    method_styles,
    save,
)


def _time_error_panel(ax, table, grid, measure, t, styles):
    for method in _methods(table):
        rows, cost, err = _finite(table, _method_rows(table, method, grid), f"{measure}_grid", t)
        if rows.size == 0:
            continue
        order = np.argsort(-table["dt"].values[rows])
        style = styles[method]
        ax.plot(cost[order], err[order], label=method, lw=1.4, ms=5, **style)
        for i, c, e in zip(rows[order], cost[order], err[order]):
            _annotate(ax, c, e, f"{table['dt'].values[i]:g}, {_grid_label(grid)}", style["color"])
    _empty_note(ax)
    ax.set_title(_time_title(table, grid, measure, t), fontsize=9)


def _total_error_panel(ax, table, measure, t, styles):
    total = charted_total(table)
    for method in _methods(table):
        rows, cost, err = _finite(table, np.intersect1d(total, _method_rows(table, method)), measure, t)
        if rows.size == 0:
            continue
        style = styles[method]
        front = pareto_front(cost, err)
        ax.plot(cost, err, ls="none", ms=4, alpha=0.35, marker=style["marker"], color=style["color"])
        ax.plot(cost[front], err[front], label=method, lw=1.4, ms=5, **style)
        for k in front:
            i = rows[k]
            _annotate(
                ax,
                cost[k],
                err[k],
                f"{table['dt'].values[i]:g}, {_grid_label(str(table['grid'].values[i]))}",
                style["color"],
            )
    _empty_note(ax)
    floor, _ = reference_error(table, measure, t)
    if np.isfinite(floor) and floor > 0 and ax.get_lines():  # below this line an error is not resolved
        ax.axhline(floor, color="0.35", ls="--", lw=1.0)
        ax.text(
            0.98,
            floor,
            "the reference's own error",
            transform=ax.get_yaxis_transform(),
            ha="right",
            va="bottom",
            fontsize=7.5,
            color="0.35",
        )
    ax.set_title(
        f"total error vs the reference ({_grid_label(table.attrs['reference_grid'])}, "
        f"dt = {table.attrs.get('reference_dt', np.nan):g})\nline: each method's cheapest points "
        f"(faint: the others)",
        fontsize=9,
    )


def _notes(table, t) -> list[str]:
    """Failed runs, runs that stop before t, methods absent at t: said under the chart."""
    notes = []
    methods = rows_where(table, role="method")
    failed = np.flatnonzero(table["status"].values != "completed")
    seen = set()
    for i in failed:
        role = str(table["role"].values[i])
        name = str(table["method"].values[i]) if role == "method" else role.upper()
        key = (name, str(table["grid"].values[i]), float(table["dt"].values[i]))
        if key in seen:
            continue
        seen.add(key)
        kind = str(table["failure_kind"].values[i]) or str(table["status"].values[i])
        notes.append(
            f"FAILED: {key[0]}, {_grid_label(key[1])}, dt = {key[2]:g}: {kind} at step "
            f"{int(table['failure_step'].values[i])}"
        )
    short = {}
    for i in methods:
        if table["t_end"].values[i] < t - 1e-9:
            short.setdefault(str(table["method"].values[i]), float(table["t_end"].values[i]))
    for method, t_end in short.items():
        notes.append(
            f"NOT CHARTED at t = {t:g}: {method} runs only to t = {t_end:g} (cost cap); see the t <= {t_end:g} chart"
        )
    return notes


# where a point's label may go, in points from the point: right above first (the reading order), then
# right below, left above, left below, straight above and below, further out
LABEL_OFFSETS = (
    (5, 3, "left", "bottom"),
    (5, -3, "left", "top"),
    (-5, 3, "right", "bottom"),
    (-5, -3, "right", "top"),
    (0, 7, "center", "bottom"),
    (0, -7, "center", "top"),
    (9, 8, "left", "bottom"),
    (9, -8, "left", "top"),
    (-9, 8, "right", "bottom"),
    (-9, -8, "right", "top"),
)


def _marker_boxes(ax, renderer) -> list:
    """The display boxes of every marker drawn in ``ax`` (each line's points, at its marker size)."""
    from matplotlib.transforms import Bbox

    boxes = []
    for line in ax.get_lines():
        if line.get_marker() in (None, "", "None", " ") or not line.get_visible():
            continue
        half = line.get_markersize() * renderer.points_to_pixels(1.0) / 2 + 1
        for x, y in ax.transData.transform(line.get_xydata()):
            if np.isfinite(x) and np.isfinite(y):
                boxes.append(Bbox([[x - half, y - half], [x + half, y + half]]))
    return boxes


def _line_points(ax, spacing: float = 3.0) -> np.ndarray:
    """Points every ``spacing`` pixels along the lines drawn in ``ax`` (display coordinates)."""
    out = [np.empty((0, 2))]
    for line in ax.get_lines():
        if line.get_linestyle() in ("None", "", " ") or not line.get_visible():
            continue
        xy = ax.transData.transform(line.get_xydata())
        for a, b in zip(xy[:-1], xy[1:]):
            if np.isfinite(a).all() and np.isfinite(b).all():
                n = max(2, int(np.hypot(*(b - a)) / spacing) + 1)
                out.append(a + (b - a) * np.linspace(0.0, 1.0, n)[:, None])
    return np.concatenate(out)


def _place_labels(fig) -> None:
    """Move each point label (``POINT_LABEL``) to the first place of ``LABEL_OFFSETS`` where it covers no
    marker (its own included), no label placed before it, no line, and stays inside its panel; failing
    that, the first such place that may cross a line; hide it where no place is free (its point keeps its
    marker and is in the table). Drawn once to measure."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        labels = [t for t in ax.texts if t.get_gid() == POINT_LABEL]
        if not labels:
            continue
        markers = _marker_boxes(ax, renderer)
        lines = _line_points(ax)
        taken = [t.get_window_extent(renderer) for t in ax.texts if t.get_gid() != POINT_LABEL and t.get_visible()]
        for text in labels:
            free = []  # (crosses a line, place) of the places clear of markers and labels
            for place in LABEL_OFFSETS:
                box = _label_box(text, place, renderer)
                inside = ax.bbox.contains(box.x0, box.y0) and ax.bbox.contains(box.x1, box.y1)
                if inside and not any(box.overlaps(other) for other in markers + taken):
                    x, y = lines[:, 0], lines[:, 1]
                    crossing = bool(((x >= box.x0) & (x <= box.x1) & (y >= box.y0) & (y <= box.y1)).any())
                    free.append((crossing, place))
                    if not crossing:
                        break
            if not free:
                text.set_visible(False)
                continue
            _, place = min(free, key=lambda f: f[0])  # the first that crosses no line, else the first
            taken.append(_label_box(text, place, renderer))


def _label_box(text, place, renderer):
    """``text`` moved to ``place`` of LABEL_OFFSETS, and its display box (a little margin around it)."""
    dx, dy, ha, va = place
    text.set_position((dx, dy))
    text.set_horizontalalignment(ha)
    text.set_verticalalignment(va)
    return text.get_window_extent(renderer).expanded(1.04, 1.1)


def workprecision_figure(
    table, measure: str = "field_l2", t: float | None = None, headline_level: float | None = None
) -> Figure:
    """Error against compute time, log-log: one panel per grid (time error) and one of the total error.

    The headline (``headline_ratio``: the fastest method over py-pde's best stock
    solver at one error level) is written under the title and marked on its panel;
    a free panel slot holds the legend. Point labels are placed clear of every marker and of each other
    (``_place_labels``); one with no free place is hidden.
    """
    t = float(table["time"].values.max()) if t is None else float(t)
    styles = method_styles(_methods(table))
    grids = _grids(table)
    nrows, ncols = _layout(len(grids) + 1)
    spare = nrows * ncols > len(grids) + 1  # a free slot: the legend goes there, not above the panels
    notes = _notes(table, t)
    head = 2.3 + (0 if spare else 0.35)
    fig = _new_figure(5.6 * ncols, 4.6 * nrows + head + 0.2 * len(notes[:15]) + 0.4)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    xlabel = f"compute time to t = {t:g} [s] (no set-up, no compilation)"
    for ax, grid in zip(axes, grids):
        _time_error_panel(ax, table, grid, measure, t, styles)
        _decorate_loglog(ax, xlabel, f"time error: {_measure(table, measure)}")
    _total_error_panel(axes[len(grids)], table, measure, t, styles)
    _decorate_loglog(axes[len(grids)], xlabel, f"total error: {_measure(table, measure)}")
    headline = headline_ratio(table, measure, t, headline_level)
    if headline is not None:
        _mark_headline(axes[grids.index(headline["grid"])], headline, styles)
    for ax in axes[len(grids) + 1 :]:
        ax.set_visible(False)
    handles = [Line2D([], [], lw=1.8, ms=7, **styles[m], label=m) for m in styles]
    h = fig.get_figheight()
    if spare:
        slot = axes[len(grids) + 1]
        legend_ax = fig.add_axes(slot.get_position())
        legend_ax.axis("off")
        legend_ax.legend(handles=handles, loc="center", fontsize=10, frameon=True, title="method", title_fontsize=10)
    else:
        fig.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, 1 - 1.6 / h),
            ncol=min(4, len(handles)),
            fontsize=9.5,
            frameon=False,
        )
    footer = 0.2 * len(notes[:15]) + 0.8
    fig.subplots_adjust(top=1 - head / h, bottom=footer / h, hspace=0.5, wspace=0.3)
    if spare:
        legend_ax.set_position(axes[len(grids) + 1].get_position())
    if headline is not None:
        text = headline_text(headline)
    elif any(_is_stock(table, m) for m in _methods(table)):
        text = "headline: no grid where py-pde's best stock solver and the fastest method reach one error level"
    else:
        text = total_headline_text(table, measure, t)
    _header(fig, table, measure, t, "Work-precision", text)
    _footer(fig, notes)
    _place_labels(fig)
    return fig


def chart_study(table, out_dir, measures=("field_l2", "cells_rms"), times=None) -> list[Path]:
    """Every chart of a work-precision table, as PNGs in ``out_dir``; returns the paths."""
    out_dir = Path(out_dir)
    times = list(table["time"].values) if times is None else list(times)
    paths = []
    for t in times:
        for measure in measures:
            tag = f"{measure}_t{t:g}"
            paths.append(save(workprecision_figure(table, measure, t), out_dir / f"workprecision_{tag}.png"))
            paths.append(save(dt_order_figure(table, measure, t), out_dir / f"error_vs_dt_{tag}.png"))
            paths.append(save(dx_order_figure(table, measure, t), out_dir / f"error_vs_dx_{tag}.png"))
    return paths
