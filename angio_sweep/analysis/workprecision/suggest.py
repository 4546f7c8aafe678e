"""What a study's runs reach: the work-precision front, the cheapest run that meets a tolerance, the total-error table."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import xarray as xr

from ...sweep.atomic import write_atomic
from ..errors import MEASURE_TEXT, measure_text
from .orders import reference_error
from .table import TOTAL_LEVELS, TOTAL_NAME, charted_total, value_at

# --- fronts ---------------------------------------------------------------------------------


def pareto_front(cost, error) -> np.ndarray:
    """Indices of the points no cheaper point beats, by increasing cost (errors then decrease)."""
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    ok = np.flatnonzero(np.isfinite(cost) & np.isfinite(error) & (error > 0) & (cost > 0))
    front, best = [], np.inf
    for i in ok[np.lexsort((error[ok], cost[ok]))]:
        if error[i] < best:
            front.append(i)
            best = error[i]
    return np.asarray(front, dtype=np.int64)


def time_at_error(cost, error, target: float) -> tuple[float, str]:
    """Cost at which a method's front first reaches ``target`` (log-log interpolation).

    Returns (cost, flag): flag "" for an interpolated value, "<=" when the
    cheapest point is already below the target (its cost is an upper bound),
    "not reached" (cost NaN) when no point reaches it.
    """
    front = pareto_front(cost, error)
    if front.size == 0:
        return np.nan, "not reached"
    c, e = np.asarray(cost, float)[front], np.asarray(error, float)[front]
    if e[0] <= target:
        return float(c[0]), "<="
    for i in range(len(front) - 1):
        if e[i] >= target >= e[i + 1]:
            w = (math.log(target) - math.log(e[i])) / (math.log(e[i + 1]) - math.log(e[i]))
            return float(math.exp(math.log(c[i]) + w * (math.log(c[i + 1]) - math.log(c[i])))), ""
    return np.nan, "not reached"


# --- the total-error table: every method, grid and dt against the reference --------------------


def _cell(value: float) -> str:
    return "-" if not np.isfinite(value) else f"{value:.2g}"


def total_error_text(table: xr.Dataset, measures=None) -> str:
    """Markdown: per error time, one line per method row on a grid coarser than the reference (its total
    error, space and time, in each measure, and its compute time to that time), the reference's own error
    (``reference_error``), then which (grid, dt) reach each of TOTAL_LEVELS in each measure with it added."""
    measures = [m for m in (measures or MEASURE_TEXT) if m in table]
    rows = charted_total(table)
    rows = rows[
        np.lexsort((table["dt"].values[rows], table["points"].values[rows], table["method"].values[rows].astype(str)))
    ]
    threshold = table.attrs.get("vessel_threshold", 0.5)
    lines = [f"Total error against the reference: {table.attrs.get('reference', '?')}; {table.attrs.get('noise', '')}."]
    for t in table["time"].values:
        lines += [
            "",
            f"t = {t:g}",
            "",
            "| method | grid | dt | "
            + " | ".join(measure_text(m, threshold) for m in measures)
            + " | compute time (s) | status |",
            "|---|---|---|" + "---|" * len(measures) + "---|---|",
        ]
        for i in rows:
            errs = [_cell(value_at(table, m, [i], t)[0]) for m in measures]
            cost = value_at(table, "compute_time", [i], t)[0]
            lines.append(
                f"| {table['method'].values[i]} | {table['grid'].values[i]} | {table['dt'].values[i]:g} | "
                + " | ".join(errs)
                + f" | {_cell(cost)} | {table['status'].values[i]} |"
            )
        lines += ["", "The reference's own error (the true error of each row above may differ by it):", ""]
        floors = {m: reference_error(table, m, float(t)) for m in measures}
        lines += [f"- {measure_text(m, threshold)}: {text}" for m, (_, text) in floors.items()]
        lines += ["", "Which runs reach each level, counting the reference's own error where measured:", ""]
        for m in measures:
            floor = floors[m][0] if np.isfinite(floors[m][0]) else 0.0
            for level in TOTAL_LEVELS:
                err = value_at(table, m, rows, t) + floor
                ok = [
                    f"{table['grid'].values[i]} dt {table['dt'].values[i]:g} ({table['method'].values[i]})"
                    for i, e in zip(rows, err)
                    if np.isfinite(e) and e <= level
                ]
                lines.append(f"- {measure_text(m, threshold)} <= {level:g}: {', '.join(ok) if ok else 'none'}")
    return "\n".join(lines) + "\n"


def write_total_error(table: xr.Dataset, out_dir, measures=None) -> Path:
    """``total-error.md`` in ``out_dir``, written atomically."""
    text = total_error_text(table, measures)
    return write_atomic(Path(out_dir) / TOTAL_NAME, lambda p: Path(p).write_text(text))


# --- suggest: the cheapest run that meets a tolerance -------------------------------------------


def has_time(table: xr.Dataset, t: float) -> bool:
    """Whether the table has errors at time ``t`` (to rounding)."""
    return bool(np.any(np.abs(table["time"].values - t) <= 1e-9 * max(1.0, t)))


def suggest(table: xr.Dataset, tol: float, measure: str = "field_l2", t: float | None = None) -> list[dict]:
    """Runs whose total error meets ``tol`` at ``t`` (default t_end), cheapest first.

    Only method rows on grids coarser than the reference count (their total
    error, space and time, is measured); cost is the compute time to reach t.
    A run meets ``tol`` by its ``bound``: its error against the reference plus
    the reference's own error where the study measured it (``reference_error``),
    so an error that lies below the reference's own is never taken at its word.
    """
    if measure not in MEASURE_TEXT:
        raise ValueError(f"unknown measure {measure!r}; expected one of: {', '.join(MEASURE_TEXT)}")
    times = table["time"].values
    t = float(times.max()) if t is None else float(t)
    if not has_time(table, t):
        raise ValueError(f"no errors at t = {t:g} in this table; its times: {', '.join(f'{v:g}' for v in times)}")
    rows = charted_total(table)
    rows = rows[table["status"].values[rows] == "completed"]
    err = value_at(table, measure, rows, t)
    cost = value_at(table, "compute_time", rows, t)
    floor, floor_text = reference_error(table, measure, t)
    bound = err + floor if np.isfinite(floor) else err
    ok = np.isfinite(bound) & (bound <= tol) & np.isfinite(cost)
    picks = []
    for i, e, b, c in zip(np.asarray(rows)[ok], err[ok], bound[ok], cost[ok]):
        picks.append(
            {
                "method": str(table["method"].values[i]),
                "grid": str(table["grid"].values[i]),
                "points": int(table["points"].values[i]),
                "dt": float(table["dt"].values[i]),
                "dx": float(table["dx"].values[i]),
                "error": float(e),
                "bound": float(b),
                "reference_error": floor,
                "reference_error_text": floor_text,
                "compute_time": float(c),
                "wall_time": float(table["wall_time"].values[i]),
                "time": t,
                "measure": measure,
            }
        )
    return sorted(picks, key=lambda p: p["compute_time"])
