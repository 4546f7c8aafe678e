"""The headline of a work-precision chart: how much sooner the fastest method reaches an error level than py-pde's own solvers."""

from __future__ import annotations

import json

import numpy as np

from ...analysis.workprecision import (
    TOTAL_LEVELS,
    suggest,
    time_at_error,
)
from .style import _finite, _grid_label, _grids, _method_rows, _methods

# error levels tried for the headline ratio, in order: the decades from 1e-3, then their halves and fifths
HEADLINE_LEVELS = (1e-3, 1e-2, 1e-4, 1e-1, 1e-5, 1e-6, 5e-4, 2e-4, 5e-3, 2e-3, 5e-5, 2e-5, 5e-2, 2e-2)


STOCK = "pypde"  # the stepper name of py-pde's own solvers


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
    return (
        rows.size > 0 and str(table["stepper"].values[rows[0]]) == STOCK
        if "stepper" in table
        else method.startswith("py-pde")
    )


def _backend(table, method: str) -> str:
    """The py-pde backend a stock solver's runs used ("numba", "numpy"), or "" if the table does not say."""
    rows = _method_rows(table, method)
    if rows.size == 0 or "stepper_json" not in table:
        return ""
    return str(json.loads(str(table["stepper_json"].values[rows[0]])).get("backend", ""))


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
    for lvl in [level] if level is not None else HEADLINE_LEVELS:
        for grid in reversed(_grids(table)):
            times = _method_times(table, grid, measure, t, lvl)
            best_stock = min((m for m in times if m in stock), key=lambda m: times[m][0], default=None)
            if best_stock is None:
                continue
            fastest = min(times, key=lambda m: times[m][0])
            (tf, ff), (ts, fs) = times[fastest], times[best_stock]
            bound = {("<=", ""): ">=", ("", "<="): "<=", ("", ""): "", ("<=", "<="): "?"}[(ff, fs)]
            found = {
                "grid": grid,
                "level": lvl,
                "fastest": fastest,
                "fastest_time": tf,
                "stock": best_stock,
                "stock_backend": _backend(table, best_stock),  # numpy is slower than numba: the chart must say
                "stock_time": ts,
                "ratio": ts / tf,
                "bound": bound,
                "time": t,
                "measure": measure,
            }
            if bound != "?":
                return found
            fallback = fallback or found
    return fallback


def headline_text(h: dict) -> str:
    """'semi-implicit is 55x faster than py-pde explicit Euler at time error 1e-3 on 256² (7.5 s vs 415 s)'."""
    if h["fastest"] == h["stock"]:
        return (
            f"py-pde's {h['stock']}{_on_backend(h)} is the fastest method to reach time error {h['level']:g} on "
            f"{_grid_label(h['grid'])}"
        )
    bound = {">=": "at least ", "<=": "at most ", "?": "~", "": ""}[h["bound"]]
    return (
        f"{h['fastest']} is {bound}{h['ratio']:.3g}x faster than py-pde's best stock solver "
        f"({h['stock']}{_on_backend(h)}) at time error {h['level']:g} on {_grid_label(h['grid'])}: "
        f"{h['fastest_time']:.3g} s vs {h['stock_time']:.3g} s"
    )


def _on_backend(h: dict) -> str:
    return f", {h['stock_backend']} backend" if h.get("stock_backend") else ""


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
        ax.plot(
            [when],
            [h["level"]],
            marker="o",
            ms=11,
            mfc="none",
            mec=styles[method]["color"],
            mew=2.0,
            ls="none",
            zorder=5,
            label="_headline",
        )
    if h["fastest"] != h["stock"]:
        ax.annotate(
            "",
            xy=(h["fastest_time"], h["level"]),
            xytext=(h["stock_time"], h["level"]),
            arrowprops={"arrowstyle": "<->", "color": "0.15", "lw": 1.4},
            zorder=4,
        )
        mid = np.sqrt(h["fastest_time"] * h["stock_time"])
        bound = {">=": "≥", "<=": "≤", "?": "~", "": ""}[h["bound"]]
        ax.text(
            mid,
            h["level"] / 1.12,
            f"{bound}{h['ratio']:.3g}x at {h['level']:g}",
            ha="center",
            va="top",
            fontsize=11,
            fontweight="bold",
            color="0.1",
            zorder=6,
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.6", "alpha": 0.9},
        )
