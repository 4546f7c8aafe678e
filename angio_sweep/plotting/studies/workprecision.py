"""Charts of a work-precision study, from its results table alone (matplotlib, Agg canvas, no pyplot state).

- ``workprecision_figure``: error against compute time on log-log axes, in the
  style of DifferentialEquations.jl's work-precision diagrams. One panel per
  grid with the time-discretisation error (against the same-grid reference),
  one line per method through its dt refinements, points labelled with dt and
  grid; a last panel with the total error against the study's reference, one
  line per method through its cheapest points over all grids and dts (its
  Pareto front). The subtitle says which noise the runs used and how converged
  the reference is; failed and capped runs are listed under the chart.
- ``dt_order_figure`` / ``dx_order_figure``: error against dt (per grid, time
  error) and against dx (total error) with the fitted orders written in the legend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ...analysis.workprecision import (
    charted_total,
    convergence_evidence,
    evidence_text,
    fit_order,
    pareto_front,
    reference_error,
    rows_where,
    spatial_sequence,
    value_at,
)
from .headline import _is_stock, _mark_headline, headline_ratio, headline_text, total_headline_text
from .style import (
    _annotate,
    _decorate_loglog,
    _empty_note,
    _finite,
    _footer,
    _grid_label,
    _grids,
    _layout,
    _measure,
    _method_rows,
    _methods,
    _new_figure,
    fill,
    method_styles,
    save,
)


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


def _declutter(fig) -> None:
    """Hide point labels that would overlap an earlier label of the same panel (drawn once to measure):
    each kept label is readable; a hidden one's point keeps its marker and is in the table."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        kept = [t.get_window_extent(renderer) for t in ax.texts if t.get_fontsize() > 8 and t.get_visible()]
        for text in ax.texts:
            if text.get_fontsize() > 8 or not text.get_visible():  # notes and the headline stay
                continue
            box = text.get_window_extent(renderer).expanded(1.05, 1.15)
            if any(box.overlaps(other) for other in kept) or not ax.bbox.contains(box.x0, box.y0):
                text.set_visible(False)
            else:
                kept.append(box)


def workprecision_figure(
    table, measure: str = "field_l2", t: float | None = None, headline_level: float | None = None
) -> Figure:
    """Error against compute time, log-log: one panel per grid (time error) and one of the total error.

    The headline (``headline_ratio``: the fastest method over py-pde's best stock
    solver at one error level) is written under the title and marked on its panel;
    a free panel slot holds the legend. Point labels that would overlap are hidden.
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
    _declutter(fig)
    return fig


def _slope_guide(ax, x, y, order: float, label: str):
    x = np.asarray(x, float)
    if x.size < 2 or not np.all(np.isfinite(y)):
        return
    xs = np.array([x.min(), x.max()])
    y0 = np.nanmax(y) * 1.6
    ax.plot(xs, y0 * (xs / xs.max()) ** order, color="0.5", ls="--", lw=0.9, label=label)


def dt_order_figure(table, measure: str = "field_l2", t: float | None = None) -> Figure:
    """Time error against dt per grid, one line per method, fitted order in the legend."""
    t = float(table["time"].values.max()) if t is None else float(t)
    styles = method_styles(_methods(table))
    grids = _grids(table)
    nrows, ncols = _layout(len(grids))
    fig = _new_figure(5.2 * ncols, 4.2 * nrows + 1.7)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax, grid in zip(axes, grids):
        all_dt = []
        all_err = []
        for method in _methods(table):
            rows = _method_rows(table, method, grid)
            err = value_at(table, f"{measure}_grid", rows, t)
            rows = rows[np.isfinite(err) & (err > 0)]  # 0: the same-grid reference itself
            if rows.size == 0:
                continue
            dt = table["dt"].values[rows]
            err = value_at(table, f"{measure}_grid", rows, t)
            order = np.argsort(dt)
            fitted = f"order {fit_order(dt, err):.2f}" if np.unique(dt).size > 1 else f"one dt ({dt[0]:g})"
            ax.plot(dt[order], err[order], lw=1.4, ms=5, label=f"{method}: {fitted}", **styles[method])
            all_dt += list(dt)
            all_err += list(err)
        if all_dt:
            _slope_guide(ax, all_dt, all_err, 1.0, "slope 1")
        _empty_note(ax)
        _decorate_loglog(ax, "dt (cell step)", f"time error: {_measure(table, measure)}")
        ax.set_title(_time_title(table, grid, measure, t, prefix=""), fontsize=9)
        if ax.get_lines():
            ax.legend(fontsize=7, loc="lower right")
    for ax in axes[len(grids) :]:
        ax.set_visible(False)
    head = _header(fig, table, measure, t, "Error against dt")
    fig.subplots_adjust(top=1 - (head + 0.45) / fig.get_figheight(), hspace=0.35, wspace=0.28)
    return fig


def _common_dt(table, method: str) -> float | None:
    """The smallest dt a method was run at on two or more grids coarser than the reference."""
    rows = np.intersect1d(charted_total(table), _method_rows(table, method))
    dts, counts = np.unique(table["dt"].values[rows], return_counts=True)
    shared = dts[counts >= 2]
    return float(shared.min()) if shared.size else None


def dx_order_figure(table, measure: str = "field_l2", t: float | None = None) -> Figure:
    """Total error against dx: the reference stepper at dt_ref (spatial error alone) and each method."""
    t = float(table["time"].values.max()) if t is None else float(t)
    styles = method_styles(_methods(table))
    fig = _new_figure(7.5, 5.6)
    ax = fig.subplots()
    dx, err = spatial_sequence(table, measure, t)
    ok = np.isfinite(err) & (err > 0)
    dx, err = dx[ok], err[ok]
    xs = list(dx)
    if dx.size:
        ax.plot(
            dx,
            err,
            color="k",
            marker="o",
            lw=2,
            label=f"reference stepper at dt = {table.attrs['reference_dt']:g}: order {fit_order(dx, err):.2f}",
        )
    for method in _methods(table):
        dt = _common_dt(table, method)
        if dt is None:
            continue
        rows = np.intersect1d(
            np.intersect1d(charted_total(table), _method_rows(table, method)),
            np.flatnonzero(np.isclose(table["dt"].values, dt)),
        )
        dx = table["dx"].values[rows]
        err = value_at(table, measure, rows, t)
        ok = np.isfinite(err) & (err > 0)  # no total error where the reference failed: nothing to draw
        if not ok.any():
            continue
        dx, err = dx[ok], err[ok]
        order = np.argsort(dx)
        ax.plot(
            dx[order],
            err[order],
            lw=1.2,
            ms=5,
            alpha=0.8,
            label=f"{method}, dt = {dt:g}: order {fit_order(dx, err):.2f}",
            **styles[method],
        )
        xs += list(dx)
    a5 = float(table.attrs.get("a5", np.nan))
    ref_dx = float(table["dx"].values[rows_where(table, role="reference")][0])
    for x, text, y in ((a5, "dx = a5", 0.02), (a5 / 2, "a5 / 2", 0.02), (ref_dx, "reference grid", 0.94)):
        ax.axvline(x, color="0.6", ls=":", lw=1)
        ax.text(
            x,
            y,
            f" {text}",
            transform=ax.get_xaxis_transform(),
            fontsize=7,
            color="0.4",
            ha="left" if text != "reference grid" else "right",
            rotation=0,
        )
    if xs:
        lo, hi = min(xs + [a5 / 2, ref_dx]), max(xs)
        ax.set_xlim(lo / 1.3, hi * 1.3)
    drawn = bool(ax.get_legend_handles_labels()[0])  # the dx markers are lines too, but unlabelled
    if not drawn:
        ax.set_ylim(1e-3, 1.0)  # an empty log axis needs positive limits
        ax.text(
            0.5,
            0.5,
            "no finite total errors\n(the reference failed, or no method ran on two grids)",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=9,
            color="0.4",
        )
    _decorate_loglog(ax, "dx (grid spacing)", f"total error: {_measure(table, measure)}")
    if drawn:
        ax.legend(fontsize=7, loc="best")
    fig.subplots_adjust(top=1 - 1.3 / fig.get_figheight())
    _header(fig, table, measure, t, "Error against dx")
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
