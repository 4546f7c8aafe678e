"""Charts of a study, from its results table alone (matplotlib, Agg canvas, no pyplot state).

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
- ``stability_figure``: per method, the (dx, dt) map marking stable runs and
  failures by kind, with explicit Euler's limit dt_max(dx) at H = 1 as a line.

Why one module of ~440 lines: every chart here reads the same table columns and shares one legend and labelling scheme; split, the charts would each restate it.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ..analysis.errors import measure_text
from ..analysis.stability import limit_curve
from ..config.steppers import LIMITED_SOLVERS
from ..analysis.workprecision import (
    _spatial_sequence,
    charted_total,
    convergence_evidence,
    evidence_text,
    fit_order,
    pareto_front,
    TOTAL_LEVELS,
    reference_error,
    rows_where,
    suggest,
    time_at_error,
    value_at,
)

# error levels tried for the headline ratio, in order: the decades from 1e-3, then their halves and fifths
HEADLINE_LEVELS = (1e-3, 1e-2, 1e-4, 1e-1, 1e-5, 1e-6, 5e-4, 2e-4, 5e-3, 2e-3, 5e-5, 2e-5, 5e-2, 2e-2)
STOCK = "pypde"  # the stepper name of py-pde's own solvers

MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h")
COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f",
           "#bcbd22")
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


def _measure(table, measure: str) -> str:
    return measure_text(measure, float(table.attrs.get("vessel_threshold", 0.5)))


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path) -> Path:
    """Write a figure as PNG (the folder is created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    return path


def method_styles(methods) -> dict[str, dict]:
    """One colour and marker per method, stable across a study's figures."""
    return {m: {"color": COLOURS[i % len(COLOURS)], "marker": MARKERS[i % len(MARKERS)]}
            for i, m in enumerate(methods)}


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


def _annotate(ax, x, y, text, color):
    ax.annotate(text, (x, y), textcoords="offset points", xytext=(5, 3), fontsize=7.5, color=color, alpha=0.95)


def _empty_note(ax):
    """Say so when a panel has nothing to draw (e.g. no vessel yet in the reference at this time)."""
    if not ax.get_lines():
        ax.text(0.5, 0.5, "no finite errors here\n(failed runs, or the measure is undefined at this time)",
                transform=ax.transAxes, ha="center", va="center", fontsize=9, color="0.4")


def _time_title(table, grid: str, measure: str, t: float, prefix: str = "time error on ") -> str:
    """Panel title: the grid, its same-grid reference, and how much that reference moves at 2 dt."""
    g = convergence_evidence(table, measure, t)["grids"].get(grid, {})
    change, smallest = g.get("dt_change", np.nan), g.get("min_time", np.nan)
    check = ""
    if np.isfinite(change) and np.isfinite(smallest) and smallest > 0:
        check = f"\nits 2 dt_ref check moves it {change:.2g} ({change / smallest:.2g} x the smallest error here)"
    return (f"{prefix}{_grid_label(grid)} (vs {_grid_label(grid)} at dt = {table.attrs.get('reference_dt', np.nan):g})"
            f"{check}")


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
            _annotate(ax, cost[k], err[k], f"{table['dt'].values[i]:g}, {_grid_label(str(table['grid'].values[i]))}",
                      style["color"])
    _empty_note(ax)
    floor, _ = reference_error(table, measure, t)
    if np.isfinite(floor) and floor > 0 and ax.get_lines():  # below this line an error is not resolved
        ax.axhline(floor, color="0.35", ls="--", lw=1.0)
        ax.text(0.98, floor, "the reference's own error", transform=ax.get_yaxis_transform(), ha="right",
                va="bottom", fontsize=7.5, color="0.35")
    ax.set_title(f"total error vs the reference ({_grid_label(table.attrs['reference_grid'])}, "
                 f"dt = {table.attrs.get('reference_dt', np.nan):g})\nline: each method's cheapest points "
                 f"(faint: the others)", fontsize=9)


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
        notes.append(f"FAILED: {key[0]}, {_grid_label(key[1])}, dt = {key[2]:g}: {kind} at step "
                     f"{int(table['failure_step'].values[i])}")
    short = {}
    for i in methods:
        if table["t_end"].values[i] < t - 1e-9:
            short.setdefault(str(table["method"].values[i]), float(table["t_end"].values[i]))
    for method, t_end in short.items():
        notes.append(f"NOT CHARTED at t = {t:g}: {method} runs only to t = {t_end:g} (cost cap); see the "
                     f"t <= {t_end:g} chart")
    return notes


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


def _header(fig, table, measure, t, what: str, headline: str | None = None):
    ev = convergence_evidence(table, measure, t)
    h = fig.get_figheight()
    fig.suptitle(f"{what}: {table.attrs['scene']} scene, {_measure(table, measure)} at t = {t:g}", fontsize=16,
                 fontweight="bold", y=1 - 0.08 / h, va="top")
    top = 0.45
    if headline:
        wrapped = fill(headline, 0.8 * fig.get_figwidth(), 14)
        fig.text(0.5, 1 - top / h, wrapped, ha="center", va="top", fontsize=12.5, color="#0b4f9c", fontweight="bold")
        top += 0.24 * (1 + wrapped.count("\n")) + 0.06
    text = fill(f"{table.attrs['noise']}  |  reference: {table.attrs['reference']}\n{evidence_text(ev, short=True)}",
                fig.get_figwidth(), 9)
    fig.text(0.5, 1 - top / h, text, ha="center", va="top", fontsize=9, color="0.2")
    return top + 0.16 * (1 + text.count("\n"))  # inches taken from the top: the panels start below


def fill(text: str, width_in: float, fontsize: float) -> str:
    """``text`` wrapped line by line to ``width_in`` inches of ``fontsize``-pt text."""
    chars = max(20, int(width_in * 72 / (0.6 * fontsize)))
    return "\n".join(part for line in text.splitlines() for part in (textwrap.wrap(line, chars) or [""]))


def _footer(fig, lines):
    if lines:
        fig.text(0.01, 0.005, "\n".join(lines[:15]) + ("\n..." if len(lines) > 15 else ""), ha="left",
                 va="bottom", fontsize=8.5, family="monospace")


def _layout(n_panels: int, ncols: int = 3):
    if n_panels == 4:
        ncols = 2  # 2 x 2, not 3 + 1 with two empty slots
    nrows = int(np.ceil(n_panels / ncols))
    return nrows, min(ncols, n_panels)


def _method_times(table, grid: str, measure: str, t: float, level: float) -> dict[str, tuple[float, str]]:
    """{method: (compute time to reach ``level`` of the time error on ``grid``, flag)} of the methods that reach it
    (``time_at_error``: flag '<=' when its cheapest point is already below, the time an upper bound)."""
    out = {}
    for method in _methods(table):
        _, cost, err = _finite(table, _method_rows(table, method, grid), f"{measure}_grid", t)
        if cost.size:
            c, flag = time_at_error(cost, err, level)
            if np.isfinite(c):
                out[method] = (c, flag)
    return out


def _is_stock(table, method: str) -> bool:
    rows = _method_rows(table, method)
    return rows.size > 0 and str(table["stepper"].values[rows[0]]) == STOCK if "stepper" in table else \
        method.startswith("py-pde")


def headline_ratio(table, measure: str = "field_l2", t: float | None = None, level: float | None = None):
    """The work-precision headline: the fastest method's time over py-pde's best stock solver's, at one error level.

    On each grid, the compute time at which each method's time error (against the
    same-grid reference) first reaches ``level`` (log-log interpolation along its
    front); the fastest of all methods and the fastest py-pde stock solver
    (stepper "pypde"). Returned for the finest grid where both reach the level:
    ``level`` if given, else the first of ``HEADLINE_LEVELS`` that some grid's two
    reach. ``bound`` is '>=' when the fastest's time is an upper bound (its cheapest
    run is already below the level), '<=' when the stock solver's is, '' when both
    are interpolated, '?' when both are bounds. None when no grid has both.
    """
    t = float(table["time"].values.max()) if t is None else float(t)
    stock = [m for m in _methods(table) if _is_stock(table, m)]
    if not stock:
        return None
    fallback = None
    for lvl in ([level] if level is not None else HEADLINE_LEVELS):
        for grid in reversed(_grids(table)):
            times = _method_times(table, grid, measure, t, lvl)
            best_stock = min((m for m in times if m in stock), key=lambda m: times[m][0], default=None)
            if best_stock is None:
                continue
            fastest = min(times, key=lambda m: times[m][0])
            (tf, ff), (ts, fs) = times[fastest], times[best_stock]
            bound = {("<=", ""): ">=", ("", "<="): "<=", ("", ""): "", ("<=", "<="): "?"}[(ff, fs)]
            found = {"grid": grid, "level": lvl, "fastest": fastest, "fastest_time": tf, "stock": best_stock,
                     "stock_time": ts, "ratio": ts / tf, "bound": bound, "time": t, "measure": measure}
            if bound != "?":
                return found
            fallback = fallback or found
    return fallback


def headline_text(h: dict) -> str:
    """'semi-implicit is 55x faster than py-pde explicit Euler at time error 1e-3 on 256² (7.5 s vs 415 s)'."""
    if h["fastest"] == h["stock"]:
        return (f"py-pde's {h['stock']} is the fastest method to reach time error {h['level']:g} on "
                f"{_grid_label(h['grid'])}")
    bound = {">=": "at least ", "<=": "at most ", "?": "~", "": ""}[h["bound"]]
    return (f"{h['fastest']} is {bound}{h['ratio']:.3g}x faster than py-pde's best stock solver "
            f"({h['stock']}) at time error {h['level']:g} on {_grid_label(h['grid'])}: "
            f"{h['fastest_time']:.3g} s vs {h['stock_time']:.3g} s")


def total_headline_text(table, measure: str, t: float) -> str:
    """Without a py-pde stock solver to compare with: the cheapest run whose total error reaches each level.

    'headline, total error: <= 0.01 from 256², dt 0.008 (6.4 s); <= 0.001 from 384², dt 0.008 (35 s)';
    a run's error counts with the reference's own added (``suggest``), which the headline then states.
    """
    if measure not in table:
        return "headline: no total error in this table"
    def run(p: dict) -> str:
        return f"{_grid_label(p['grid'])}, dt {p['dt']:g} ({p['compute_time']:.3g} s)"

    parts = []
    for level in TOTAL_LEVELS:
        picks = suggest(table, level, measure, t)
        parts.append(f"<= {level:g} from {run(picks[0])}" if picks else f"<= {level:g} by no run")
    reached = suggest(table, np.inf, measure, t)
    if not picks and reached:  # the finest level missed: how close the best run came
        best = min(reached, key=lambda p: p["bound"])
        below = " (below the reference's own error)" if best["error"] < best["reference_error"] else ""
        parts.append(f"smallest {best['error']:.3g}{below}: {run(best)}")
    floor = reached[0]["reference_error"] if reached else np.nan
    if np.isfinite(floor):  # suggest counts it: an error below the reference's own is not taken at its word
        parts.append(f"a level counts each error plus the reference's own error, {floor:.2g}")
    return "headline, total error: " + "; ".join(parts)


def _mark_headline(ax, h: dict, styles) -> None:
    """The headline on its panel: the error level as a line, the two methods' times on it, the ratio."""
    ax.axhline(h["level"], color="0.25", lw=0.9, ls=":", zorder=1)
    for method, when in ((h["fastest"], h["fastest_time"]), (h["stock"], h["stock_time"])):
        ax.plot([when], [h["level"]], marker="o", ms=11, mfc="none", mec=styles[method]["color"], mew=2.0,
                ls="none", zorder=5, label="_headline")
    if h["fastest"] != h["stock"]:
        ax.annotate("", xy=(h["fastest_time"], h["level"]), xytext=(h["stock_time"], h["level"]),
                    arrowprops={"arrowstyle": "<->", "color": "0.15", "lw": 1.4}, zorder=4)
        mid = np.sqrt(h["fastest_time"] * h["stock_time"])
        bound = {">=": "≥", "<=": "≤", "?": "~", "": ""}[h["bound"]]
        ax.text(mid, h["level"] / 1.12, f"{bound}{h['ratio']:.3g}x at {h['level']:g}", ha="center", va="top",
                fontsize=11, fontweight="bold", color="0.1", zorder=6,
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.6", "alpha": 0.9})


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


def workprecision_figure(table, measure: str = "field_l2", t: float | None = None,
                         headline_level: float | None = None) -> Figure:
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
    for ax in axes[len(grids) + 1:]:
        ax.set_visible(False)
    handles = [Line2D([], [], lw=1.8, ms=7, **styles[m], label=m) for m in styles]
    h = fig.get_figheight()
    if spare:
        slot = axes[len(grids) + 1]
        legend_ax = fig.add_axes(slot.get_position())
        legend_ax.axis("off")
        legend_ax.legend(handles=handles, loc="center", fontsize=10, frameon=True, title="method",
                         title_fontsize=10)
    else:
        fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 1 - 1.6 / h),
                   ncol=min(4, len(handles)), fontsize=9.5, frameon=False)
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
    for ax in axes[len(grids):]:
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
    dx, err = _spatial_sequence(table, measure, t)
    ok = np.isfinite(err) & (err > 0)
    dx, err = dx[ok], err[ok]
    xs = list(dx)
    if dx.size:
        ax.plot(dx, err, color="k", marker="o", lw=2,
                label=f"reference stepper at dt = {table.attrs['reference_dt']:g}: order {fit_order(dx, err):.2f}")
    for method in _methods(table):
        dt = _common_dt(table, method)
        if dt is None:
            continue
        rows = np.intersect1d(np.intersect1d(charted_total(table), _method_rows(table, method)),
                              np.flatnonzero(np.isclose(table["dt"].values, dt)))
        dx = table["dx"].values[rows]
        err = value_at(table, measure, rows, t)
        ok = np.isfinite(err) & (err > 0)  # no total error where the reference failed: nothing to draw
        if not ok.any():
            continue
        dx, err = dx[ok], err[ok]
        order = np.argsort(dx)
        ax.plot(dx[order], err[order], lw=1.2, ms=5, alpha=0.8,
                label=f"{method}, dt = {dt:g}: order {fit_order(dx, err):.2f}", **styles[method])
        xs += list(dx)
    a5 = float(table.attrs.get("a5", np.nan))
    ref_dx = float(table["dx"].values[rows_where(table, role="reference")][0])
    for x, text, y in ((a5, "dx = a5", 0.02), (a5 / 2, "a5 / 2", 0.02), (ref_dx, "reference grid", 0.94)):
        ax.axvline(x, color="0.6", ls=":", lw=1)
        ax.text(x, y, f" {text}", transform=ax.get_xaxis_transform(), fontsize=7, color="0.4",
                ha="left" if text != "reference grid" else "right", rotation=0)
    if xs:
        lo, hi = min(xs + [a5 / 2, ref_dx]), max(xs)
        ax.set_xlim(lo / 1.3, hi * 1.3)
    drawn = bool(ax.get_legend_handles_labels()[0])  # the dx markers are lines too, but unlabelled
    if not drawn:
        ax.set_ylim(1e-3, 1.0)  # an empty log axis needs positive limits
        ax.text(0.5, 0.5, "no finite total errors\n(the reference failed, or no method ran on two grids)",
                transform=ax.transAxes, ha="center", va="center", fontsize=9, color="0.4")
    _decorate_loglog(ax, "dx (grid spacing)", f"total error: {_measure(table, measure)}")
    if drawn:
        ax.legend(fontsize=7, loc="best")
    fig.subplots_adjust(top=1 - 1.3 / fig.get_figheight())
    _header(fig, table, measure, t, "Error against dx")
    return fig


# --- stability maps ------------------------------------------------------------------------


def _limits(table, dx, solver: str = "euler") -> np.ndarray:
    a = table.attrs
    return limit_curve(dx, float(a["param_D"]), float(a["param_M"]), float(a["param_mu"]), int(a.get("dim", 2)),
                       solver)


def _grid_names(ax, table, rows):
    """The grid of each dx column, written above the panel (dx alone hides the cost)."""
    columns = dict(zip(table["dx"].values[rows].astype(float), table["grid"].values[rows].astype(str)))
    transform = ax.get_xaxis_transform()
    for dx, grid in columns.items():
        ax.text(dx, 1.01, _grid_label(grid), transform=transform, ha="center", va="bottom", fontsize=6.5,
                color="0.35")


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
            sel = rows[np.where(table["stable"].values[rows].astype(bool), "stable",
                                table["failure_kind"].values[rows].astype(str)) == kind]
            if sel.size == 0:
                continue
            ax.scatter(table["dx"].values[sel], table["field_dt"].values[sel], marker=marker, s=46,
                       c=colour if filled else "none", edgecolors=colour, linewidths=1.2, zorder=3)
            if kind != "stable":
                for i in sel:
                    ax.annotate(str(int(table["failure_step"].values[i])), (table["dx"].values[i],
                                table["field_dt"].values[i]), textcoords="offset points", xytext=(5, -3),
                                fontsize=6, color=colour)
        ax.plot(dx_line, euler, color="k", lw=1.2)
        solver = str(table["solver"].values[rows[0]])
        if solver in LIMITED_SOLVERS and solver not in ("euler", "crank-nicolson"):  # CN's line is Euler's
            ax.plot(dx_line, _limits(table, dx_line, solver), color="k", lw=1.0, ls="--")
        _decorate_loglog(ax, "dx", "field dt")
        ax.set_title(method, fontsize=9, pad=14)
        _grid_names(ax, table, rows)
    for ax in axes[len(methods):]:
        ax.set_visible(False)
    handles = [Line2D([], [], ls="none", marker=m, markersize=7, markerfacecolor=c if f else "none",
                      markeredgecolor=c, label=k) for k, (m, c, f) in OUTCOME_STYLE.items() if k != "missing"]
    handles.append(Line2D([], [], color="k", lw=1.2, label="explicit Euler limit at H = 1"))
    handles.append(Line2D([], [], color="k", lw=1.0, ls="--",
                          label="the solver's own limit at H = 1 (RK4, AB2; implicit Euler's fixed point)"))
    h = fig.get_figheight()  # the heading is laid out in inches: it must not depend on the number of rows
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 1 - 0.62 / h), ncol=5, fontsize=8,
               frameon=False)
    fig.suptitle(f"Stability maps: {table.attrs['scene']} scene, {int(table.attrs['steps'])} steps per point",
                 fontsize=12, fontweight="bold", y=1 - 0.06 / h)
    fig.text(0.5, 1 - 0.38 / h, f"{table.attrs['noise']}  |  checks: {table.attrs['checks']}  |  number: step at "
             f"which the failure was detected", ha="center", va="top", fontsize=8)
    fig.subplots_adjust(top=1 - 1.75 / h, hspace=0.45, wspace=0.3)
    return fig


# --- everything for a study ------------------------------------------------------------------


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


def chart_stability(table, out_dir) -> list[Path]:
    return [save(stability_figure(table), Path(out_dir) / "stability_map.png")]
