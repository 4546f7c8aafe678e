"""Fitted orders and the convergence evidence of a work-precision table's reference."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from ..errors import MEASURE_TEXT
from .table import MUCH_LESS, charted_total, rows_where, value_at


def fit_order(x, y) -> float:
    """Slope of log y against log x over the finite positive points (NaN with fewer than two)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if np.count_nonzero(ok) < 2 or np.unique(x[ok]).size < 2:
        return np.nan
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def spatial_sequence(table: xr.Dataset, measure: str, t: float) -> tuple[np.ndarray, np.ndarray]:
    """(dx, error) of the reference stepper at the reference dt on each coarser grid, finest first.

    These are the same-grid references (and the reference's grid check): their
    error against the reference is the spatial error alone.
    """
    coarse = table["points"].values < table.attrs["reference_points"]
    rows = np.flatnonzero(coarse & np.isin(table["role"].values, ["grid-reference", "reference-grid-check"]))
    rows = rows[np.unique(table["grid"].values[rows], return_index=True)[1]]
    dx = table["dx"].values[rows]
    err = value_at(table, measure, rows, t)
    order = np.argsort(dx)
    return dx[order], err[order]


def reference_relative_order(a: float, b: float, ratio: float) -> float:
    """The order p of e(dx) = C dx^p from errors measured against a finer reference run.

    Two grids at a = dx_1 / dx_ref > b = dx_0 / dx_ref > 1 have errors against
    the reference C (dx^p - dx_ref^p), whose ratio is (a^p - 1) / (b^p - 1): p
    solves that for the observed ``ratio`` (bisection; it rises monotonically
    from ln a / ln b at p -> 0). NaN when the ratio is not above that limit
    (the error does not fall with dx) or any input is not finite.
    """
    if not (np.isfinite(a) and np.isfinite(b) and np.isfinite(ratio)) or not a > b > 1:
        return np.nan
    excess = lambda p: (a**p - 1) / (b**p - 1) - ratio  # noqa: E731
    low, high = 1e-6, 1.0
    if excess(low) >= 0:
        return np.nan
    while excess(high) < 0:
        high *= 2
        if high > 64:
            return np.nan
    for _ in range(100):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if excess(mid) < 0 else (low, mid)
    return float(0.5 * (low + high))


def _reference_evidence(table: xr.Dataset, measure: str, t: float) -> dict:
    """The reference's own checks of ``convergence_evidence``: dt_change, grid_change and the space_* estimates."""

    def one(role):
        rows = rows_where(table, role=role)
        return float(value_at(table, measure, rows, t)[0]) if rows.size and measure in table else np.nan

    out = {
        "measure": measure,
        "time": t,
        "dt_change": one("reference-dt-check"),
        "grid_change": one("reference-grid-check"),
    }
    dx, err = spatial_sequence(table, measure, t) if measure in table else (np.array([]), np.array([]))
    out["space_dx"], out["space_error"] = [float(v) for v in dx], [float(v) for v in err]
    ratio = float(err[1] / err[0]) if err.size >= 2 and err[0] > 0 else np.nan
    out["space_ratio"] = ratio
    ref_rows = rows_where(table, role="reference")
    dx_ref = float(table["dx"].values[ref_rows[0]]) if ref_rows.size else np.nan
    order = reference_relative_order(dx[1] / dx_ref, dx[0] / dx_ref, ratio) if err.size >= 2 else np.nan
    out["space_order"] = order
    nominal = reference_space_order(table)
    out["space_order_nominal"] = nominal
    # the lower of the scheme's order and the observed one: the larger estimate. A scheme converges no faster than
    # its order, and grids outside the asymptotic range (an observed order below it) must not be trusted to
    out["space_estimate"] = (
        float(err[0] / ((dx[0] / dx_ref) ** min(order, nominal) - 1)) if np.isfinite(order) else np.nan
    )
    return out


def reference_space_order(table: xr.Dataset) -> float:
    """The order in dx of the reference's scheme (its stepper's space_order; 2 where the table does not say)."""
    rows = rows_where(table, role="reference")
    if not rows.size or "stepper_json" not in table:
        return 2.0
    return float(json.loads(str(table["stepper_json"].values[rows[0]])).get("space_order", 2))


def reference_space_error(table: xr.Dataset, measure: str, t: float) -> float:
    """The spatial part of ``reference_error`` alone (NaN where the study could not estimate it)."""
    return float(_reference_evidence(table, measure, t)["space_estimate"])


def reference_error(table: xr.Dataset, measure: str, t: float) -> tuple[float, str]:
    """The reference's own error in ``measure`` at ``t``, as far as the study measured it; (estimate, what it holds).

    A total error is measured against the reference, so the true one can be
    larger or smaller by the reference's own error. The estimate adds the two
    parts the study measures: the dt check's change (about the reference's time
    error, the scheme being first order in dt) and the spatial estimate from the
    coarser grids' rate (``convergence_evidence``). A part not measured is
    named in the text; NaN when neither is.
    """
    ev = _reference_evidence(table, measure, t)
    parts, missing, notes = [], [], []
    if np.isfinite(ev["dt_change"]):
        parts.append(("dt check", ev["dt_change"]))
    else:
        missing.append("time (no dt check)")
    if np.isfinite(ev["space_estimate"]):
        parts.append(("space", ev["space_estimate"]))
        if ev["space_order"] < ev["space_order_nominal"] - 1:
            notes.append(
                f"the grids' observed order in space ({ev['space_order']:.2g}) is below the scheme's "
                f"({ev['space_order_nominal']:g}): the space part extrapolates with the observed one"
            )
    elif len(ev["space_error"]) >= 2:
        missing.append("space (no positive order fits the coarser grids' errors)")
    else:
        missing.append("space (no rate: fewer than two coarser grids)")
    text = " + ".join(f"{name} {value:.2g}" for name, value in parts)
    if missing:
        text += ("; " if text else "") + f"not measured: {', '.join(missing)}"
    for note in notes:
        text += f"; {note}"
    return (float(sum(v for _, v in parts)) if parts else np.nan), text


def convergence_evidence(table: xr.Dataset, measure: str, t: float) -> dict:
    """How much the reference's last refinement changes ``measure`` at ``t``, against the errors charted.

    ``dt_change``: the reference at the check dt (2 dt) against the reference;
    for a first-order scheme this is about the reference's own time error.
    ``grid_change``: the reference stepper one grid coarser against the
    reference: that grid's spatial error. With two or more coarser grids the
    observed ratio ``space_ratio`` of their errors gives the order p
    (``reference_relative_order``) and, if that order holds, the reference's own
    spatial error ``space_estimate = grid_change / ((dx_check / dx_ref)^p - 1)``
    with p the lower of the observed order and the reference scheme's
    (``space_order_nominal``: no scheme converges faster than its order, and an
    observed order below it, named in the text, means the grids are not yet in
    the asymptotic range) (NaN when the error does not fall).
    ``grids``: per method grid, the same-grid reference at the check dt
    against itself at the reference dt (``dt_change``) and the smallest
    time error charted there (``min_time``). ``min_total``: the smallest
    total error charted.
    """
    out = _reference_evidence(table, measure, t)
    total = value_at(table, measure, charted_total(table), t)
    out["min_total"] = float(np.nanmin(total)) if np.any(np.isfinite(total)) else np.nan
    per_grid = {}
    methods = rows_where(table, role="method")
    for grid in dict.fromkeys(table["grid"].values[methods]):
        checks = np.intersect1d(
            rows_where(table, grid=grid),
            np.union1d(rows_where(table, role="grid-reference-dt-check"), rows_where(table, role="reference-dt-check")),
        )
        change = float(value_at(table, f"{measure}_grid", checks, t)[0]) if checks.size else np.nan
        errs = value_at(table, f"{measure}_grid", np.intersect1d(methods, rows_where(table, grid=grid)), t)
        per_grid[str(grid)] = {
            "dt_change": change,
            "min_time": float(np.nanmin(errs)) if np.any(np.isfinite(errs)) else np.nan,
        }
    out["grids"] = per_grid
    return out


def _verdict(change: float, smallest: float) -> str:
    if not (np.isfinite(change) and np.isfinite(smallest)) or smallest <= 0:
        return "n/a"
    ratio = change / smallest
    word = "converged" if ratio < MUCH_LESS else "marginal" if ratio < 0.5 else "NOT converged"
    return f"{change:.2g} = {ratio:.2g} x the smallest charted error {smallest:.2g}: {word}"


def _space_text(ev: dict) -> str:
    if not np.isfinite(ev["grid_change"]):
        return "n/a"
    text = f"one grid coarser changes it by {ev['grid_change']:.2g}"
    if not np.isfinite(ev["space_ratio"]):
        return text + " (one coarser grid only: no rate observed)"
    text += (
        f", the refinement before by {ev['space_ratio']:.2g} x more (order {ev['space_order']:.2f}; "
        f"the scheme's {ev['space_order_nominal']:g})"
    )
    if not np.isfinite(ev["space_estimate"]):
        return text + ": the spatial error does NOT fall: NOT converged"
    return (
        text + f"; if that rate holds, the reference's own spatial error is about "
        f"{_verdict(ev['space_estimate'], ev['min_total'])}"
    )


def _dt_verdict(change: float, smallest: float) -> str:
    if not np.isfinite(change):
        return "n/a: no completed dt-check run (check_time / check_each_grid = false, or it failed)"
    return _verdict(change, smallest)


def evidence_text(ev: dict, short: bool = False) -> str:
    """One line (short) or several: the reference's convergence at one measure and time."""
    dt = _dt_verdict(ev["dt_change"], ev["min_total"])
    if short:
        return f"reference at t = {ev['time']:g}: in dt, 2 dt_ref changes it by {dt}\nin space, {_space_text(ev)}"
    lines = [
        f"{ev['measure']} at t = {ev['time']:g}:",
        f"  total error: reference at 2 dt_ref changes it by {dt}",
        f"  total error: in space, {_space_text(ev)}",
    ]
    unchecked = [grid for grid, g in ev["grids"].items() if not np.isfinite(g["dt_change"])]
    for grid, g in ev["grids"].items():
        if grid not in unchecked:
            lines.append(
                f"  time error on {grid}: same-grid reference at 2 dt_ref changes it by "
                f"{_dt_verdict(g['dt_change'], g['min_time'])}"
            )
    if unchecked:  # one line for all of them: a study without dt checks would otherwise repeat it per grid
        lines.append(
            f"  time error on {', '.join(unchecked)}: same-grid reference at 2 dt_ref changes it by "
            f"{_dt_verdict(np.nan, np.nan)}"
        )
    return "\n".join(lines)


def convergence_summary(table: xr.Dataset) -> str:
    return "\n".join(
        evidence_text(convergence_evidence(table, m, float(t))) for t in table["time"].values for m in MEASURE_TEXT
    )
