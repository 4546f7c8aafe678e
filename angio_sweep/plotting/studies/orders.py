"""Error against dt (per grid: the time error) and against dx (the total error), with the fitted orders in the legend."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ...analysis.workprecision import (
    charted_total,
    fit_order,
    rows_where,
    spatial_sequence,
    value_at,
)
from .style import (
    _decorate_loglog,
    _empty_note,
    _grids,
    _header,
    _layout,
    _measure,
    _method_rows,
    _methods,
    _new_figure,
    _time_title,
    method_styles,
)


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
