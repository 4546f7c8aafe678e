"""Error measures of a run against a reference run: what a user of the results cares about.

- ``field_l2`` / ``field_max``: f at a time, RMS over the domain and max norm, after
  mapping both fields onto a common grid: the finer one is interpolated onto the
  coarser one's cell centres, cubically (4-point Lagrange per axis, fourth order:
  ``cubic_along``), so that the interpolant's error stays below a fourth-order
  run's own. Interpolation
  never refines the coarse field, so the error is not inflated by the interpolant
  of the coarse solution.
- ``field_l2_degraded``: f, RMS over the degraded region only (the common-grid
  nodes where the reference's f < 0.99). The whole-domain RMS is mostly untouched
  matrix (f = 1 in both) and hides the error where the cells have been.
- ``cells_rms``: the cell positions at a time, sqrt(mean over cells of |x_i - x_i,ref|^2).
  Cells keep their index from the shared initial draw, so this is well defined.
- ``vessel_area``: |A - A_ref| / A_ref with A = ``metrics.vessel_area`` (f below a
  threshold, 0.5 by default: a study may lower the bar where f never gets that low),
  each on its own grid (an area needs no interpolation).

Missing snapshots (a run that stopped early, or a shorter run) give NaN.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from .metrics import vessel_area

SPACE = ("x", "y", "z")
DEGRADED_BELOW = 0.99  # the degraded region of field_l2_degraded: where the reference's f < this
MEASURE_TEXT = {
    "field_l2": "f, RMS over the domain",
    "field_max": "f, max norm",
    "field_l2_degraded": f"f, RMS where the reference's f < {DEGRADED_BELOW:g}",
    "cells_rms": "cell positions, RMS over cells",
    "vessel_area": "vessel area, relative",
}


def measure_text(measure: str, threshold: float = 0.5) -> str:
    """The measure in words (with the vessel threshold where it matters)."""
    if measure == "vessel_area":
        return f"vessel area (f < {threshold:g}), relative"
    return MEASURE_TEXT[measure]


MEASURE_UNITS = {
    "field_l2": "1",
    "field_max": "1",
    "field_l2_degraded": "1",
    "cells_rms": "length unit",
    "vessel_area": "1",
}


def _space(da: xr.DataArray) -> list[str]:
    return [d for d in da.dims if d in SPACE]


def common_grid(a: xr.DataArray, b: xr.DataArray) -> tuple[xr.DataArray, xr.DataArray]:
    """``a`` and ``b`` on the coarser of their two grids (per axis), the finer interpolated cubically.

    On identical coordinates nothing is interpolated. Cell centres of a coarser
    grid on the same domain lie inside the finer grid's centres, so no value is
    extrapolated.
    """
    space = _space(a)
    if all(a.sizes[d] == b.sizes[d] and np.allclose(a[d].values, b[d].values, rtol=0, atol=1e-12) for d in space):
        return a, b.assign_coords({d: a[d] for d in space})
    target = {d: (a[d] if a.sizes[d] <= b.sizes[d] else b[d]) for d in space}
    return _onto(a, target), _onto(b, target)


def _onto(da: xr.DataArray, target: dict) -> xr.DataArray:
    """``da`` at the target coordinates, axis by axis, by cubic interpolation (``cubic_along``)."""
    out = da
    for d in target:
        if not (out.sizes[d] == target[d].size and np.array_equal(out[d].values, target[d].values)):
            out = cubic_along(out, d, np.asarray(target[d].values, float))
    return out


def cubic_weights(s: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(first index, (len(s), 4) weights) of 4-point Lagrange interpolation at fractional indices ``s``.

    The four points are the two on each side of s, shifted inwards at the ends of
    the n points, so the interpolant is of fourth order everywhere (error O(dx^4) for
    smooth data), consistent with the fourth-order field: a linear interpolant's
    O(dx^2) error would otherwise mask a fourth-order run's own error.
    """
    first = np.clip(np.floor(s).astype(np.int64) - 1, 0, n - 4)
    t = s - first  # in [0, 3]: the position among the four points
    weights = np.stack(
        [
            -(t - 1.0) * (t - 2.0) * (t - 3.0) / 6.0,
            t * (t - 2.0) * (t - 3.0) / 2.0,
            -t * (t - 1.0) * (t - 3.0) / 2.0,
            t * (t - 1.0) * (t - 2.0) / 6.0,
        ],
        axis=-1,
    )
    return first, weights


def cubic_along(da: xr.DataArray, dim: str, coords: np.ndarray) -> xr.DataArray:
    """``da`` interpolated along ``dim`` onto ``coords`` (inside its range): cubic on an even grid of 4+ points,
    else linear."""
    x = np.asarray(da[dim].values, float)
    step = np.diff(x)
    if x.size < 4 or not np.allclose(step, step[0], rtol=1e-9, atol=0.0):
        return da.interp({dim: coords}, method="linear")
    first, weights = cubic_weights((coords - x[0]) / step[0], x.size)
    axis = da.get_axis_num(dim)
    values = np.moveaxis(da.values, axis, -1)
    out = sum(values[..., first + k] * weights[:, k] for k in range(4))
    out = np.moveaxis(out, -1, axis)
    return xr.DataArray(
        out, dims=da.dims, coords={**{c: da[c] for c in da.coords if dim not in da[c].dims}, dim: coords}
    )


def field_errors(f: xr.DataArray, f_ref: xr.DataArray) -> tuple[float, float, float]:
    """(RMS, max, RMS where f_ref < DEGRADED_BELOW) of f - f_ref on the common grid; NaN if either is missing.

    The degraded RMS is NaN where the reference has no degraded node.
    """
    if f is None or f_ref is None:
        return np.nan, np.nan, np.nan
    a, b = common_grid(f, f_ref)
    diff = (a - b).values
    if diff.size == 0 or not np.all(np.isfinite(diff)):
        return np.nan, np.nan, np.nan
    degraded = b.values < DEGRADED_BELOW
    rms_degraded = float(np.sqrt(np.mean(diff[degraded] ** 2))) if degraded.any() else np.nan
    return float(np.sqrt(np.mean(diff**2))), float(np.max(np.abs(diff))), rms_degraded


def cells_rms(position: xr.DataArray, position_ref: xr.DataArray) -> float:
    """sqrt(mean over cells of |x_i - x_i,ref|^2) of two (cell, axis) arrays; NaN if either is missing."""
    if position is None or position_ref is None:
        return np.nan
    diff = position.values - position_ref.values
    return float(np.sqrt(np.mean(np.sum(diff**2, axis=-1))))


def vessel_area_error(f: xr.DataArray, f_ref: xr.DataArray, threshold: float = 0.5) -> float:
    """|A - A_ref| / A_ref of the vessel areas; NaN if either is missing or the reference has no vessel."""
    if f is None or f_ref is None:
        return np.nan
    area = float(vessel_area(f, threshold))
    area_ref = float(vessel_area(f_ref, threshold))
    if not area_ref > 0:
        return np.nan
    return abs(area - area_ref) / area_ref


def _at(da: xr.DataArray, dim: str, t: float):
    """The snapshot of ``da`` at time ``t`` (to a relative 1e-9), or None."""
    values = da[dim].values
    if values.size == 0:
        return None
    k = int(np.argmin(np.abs(values - t)))
    if abs(values[k] - t) > 1e-9 * max(1.0, abs(t)):
        return None
    frame = da.isel({dim: k})
    return None if not np.all(np.isfinite(frame.values)) else frame


def snapshot_f(ds: xr.Dataset, t: float):
    return _at(ds["f"], "time", t)


def snapshot_cells(ds: xr.Dataset, t: float):
    return _at(ds["position"], "cell_time", t)


def run_errors(ds: xr.Dataset, ref: xr.Dataset, times, threshold: float = 0.5) -> dict[str, np.ndarray]:
    """Every measure of ``ds`` against ``ref`` at each of ``times``: {measure: array over times}.

    ``threshold``: the vessel is f < threshold (``vessel_area``).
    """
    out = {m: np.full(len(times), np.nan) for m in MEASURE_TEXT}
    for k, t in enumerate(times):
        f, f_ref = snapshot_f(ds, t), snapshot_f(ref, t)
        out["field_l2"][k], out["field_max"][k], out["field_l2_degraded"][k] = field_errors(f, f_ref)
        out["cells_rms"][k] = cells_rms(snapshot_cells(ds, t), snapshot_cells(ref, t))
        out["vessel_area"][k] = vessel_area_error(f, f_ref, threshold)
    return out
