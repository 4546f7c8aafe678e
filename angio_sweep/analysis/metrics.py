"""Metrics of a run or a sweep: vessel geometry from f, statistics of the cell trajectories.

Inputs are laid out as in :mod:`angio_sweep.simulation.dataset`: ``f(..., time, x, y)`` on cell-centred,
uniformly spaced ``x``/``y`` coordinates, and ``position``/``velocity(..., cell_time, cell, axis)``.
Any extra leading dimensions (a combined sweep: mu, M, vegf, seed, ...) are carried through.
Every metric is a DataArray with ``units`` and ``long_name``; a frame of f holding NaN (a
padded entry of a combined sweep, e.g. a run that stopped early) gives NaN vessel metrics.

Vessel metrics work on the vessel mask f < threshold. Per 2-D frame (via ``xr.apply_ufunc``,
vectorised over the other dimensions and dask-parallel when the input is chunked):

* skeleton: ``skimage.morphology.skeletonize`` of the mask;
* length: links between 8-neighbouring skeleton pixels, dx or dy per orthogonal link and
  hypot(dx, dy) per diagonal link (a diagonal link between two pixels that also share an
  orthogonal skeleton neighbour is skipped: that path is already counted by the two
  orthogonal links), plus at each skeleton end what thinning cut off: the distance from the
  end pixel to the vessel boundary in pixels (Euclidean distance transform minus half a
  pixel; thinning works in pixels, so on a grid with dx != dy it cuts as many pixels off the
  coarser axis as off the finer), times the length of a pixel along the skeleton's direction
  over its last 4 links: dx along x, dy along y, sqrt((dx^2 + dy^2) / 2) along a diagonal
  (h in every direction on a square grid). An isolated skeleton pixel gets twice its
  distance to the boundary in length units (a round blob reads its diameter). The domain
  edge is not a boundary: an end there extends to the edge. Measured on a 200 x 200
  grid (spacing h = 0.25), true length 30: strips along x 1 to 6 wide read 30.10 / 29.96,
  one 0.5 wide (2 grid cells) 29.50, along the diagonal 29.64; a T of arms 40 + 20 reads
  60.08; a disc of diameter 4 reads 3.75. The {1, sqrt 2} chain code is exact along the
  axes and the diagonals and over-reads other directions, by up to 8.2 % at 22.5 degrees
  (5.5 % averaged over directions): the annulus of mid radius 13.5 reads 89.25 for 84.82
  (+5.2 %);
* branch points: skeleton pixels with >= 3 skeleton pixels among their 8 neighbours,
  clustered into 8-connected components, one per junction. Thinning leaves spurs at sharp
  convex corners: a square-ended strip at an oblique angle, 8 or more grid spacings wide,
  gains 1 or 2 branch points (and the spurs' length); round-ended ones give none;
* segments: 8-connected components of the mask.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from ..sweep.derived import read_table
from ..sweep.folder import analysis_path
from ..sweep.folder_errors import CorruptRunWarning, FolderFileError
from ..sweep.runfile import RUN_SUFFIX, read_run, write_run
from .skeleton import component_count, junction_count, skeleton, skeleton_length

SPACE = ("x", "y")  # the skeleton metrics are 2-D
AXES = ("x", "y", "z")
CACHE_NAME = "metrics.nc"
TUMOUR = (50.0, 0.0)  # the VEGF source of the tumour scene


def _with_attrs(da: xr.DataArray, name: str, long_name: str, units: str) -> xr.DataArray:
    return da.rename(name).assign_attrs(long_name=long_name, units=units)


def _space(f: xr.DataArray) -> list[str]:
    return [d for d in f.dims if d in AXES]


def _spacing(da: xr.DataArray, dim: str) -> float:
    """Grid spacing of the uniform coordinate ``dim`` (length unit)."""
    if dim not in da.coords:
        raise ValueError(f"'{dim}' has no coordinate values: the grid spacing comes from them")
    return float(np.diff(da[dim].values).mean())


def _merge(parts) -> xr.Dataset:
    """Metrics into one Dataset, keeping each variable's attrs but none at the Dataset level."""
    merged = xr.merge(parts, join="exact")
    merged.attrs = {}
    return merged


def _frame_metric(values: xr.DataArray, f: xr.DataArray, name: str, long_name: str, units: str):
    """A per-frame vessel metric, NaN where the frame of f is not complete."""
    complete = f.notnull().all(_space(f))
    return _with_attrs(values.where(complete), name, long_name, units)


# --- vessel area -------------------------------------------------------------------------


def vessel_mask(f: xr.DataArray, threshold: float = 0.5) -> xr.DataArray:
    """Vessel mask (unit 1, boolean): True where f < threshold (matrix degraded to vessel)."""
    mask = f < threshold
    return _with_attrs(mask, "vessel_mask", f"vessel mask f < {threshold}", "1")


def vessel_area(f: xr.DataArray, threshold: float = 0.5) -> xr.DataArray:
    """Vessel area (length unit^d): number of grid cells with f < threshold x the cell area.

    The cell area is the product of the coordinate spacings of the spatial dims of f.
    """
    space = _space(f)
    cell = np.prod([_spacing(f, d) for d in space])
    area = vessel_mask(f, threshold).sum(space) * cell
    return _frame_metric(area, f, "vessel_area", f"vessel area (f < {threshold})", f"length unit^{len(space)}")


def vessel_area_growth(f: xr.DataArray, threshold: float = 0.5) -> xr.DataArray:
    """Vessel area growth rate (length unit^d / time unit): d(vessel_area)/d(time).

    Second-order central differences in the interior, one-sided at the ends
    (``DataArray.differentiate``); needs at least two snapshots.
    """
    area = vessel_area(f, threshold)
    growth = area.differentiate("time")
    return _with_attrs(
        growth,
        "vessel_area_growth",
        f"growth rate of the vessel area (f < {threshold})",
        f"{area.attrs['units']}/time unit",
    )


def _per_frame(func, *arrays: xr.DataArray, dtype, frame_output: bool = False, **kwargs) -> xr.DataArray:
    """Apply ``func`` to every (x, y) frame of ``arrays``: a scalar per frame, or a frame."""
    return xr.apply_ufunc(
        func,
        *arrays,
        kwargs=kwargs,
        input_core_dims=[list(SPACE)] * len(arrays),
        output_core_dims=[list(SPACE) if frame_output else []],
        vectorize=True,
        dask="parallelized",
        output_dtypes=[dtype],
    )


# --- skeleton metrics (xarray) -----------------------------------------------------------


def vessel_skeleton(f: xr.DataArray, threshold: float = 0.5) -> xr.DataArray:
    """Vessel skeleton (unit 1, boolean, dims of f): ``skeletonize`` of the mask f < threshold."""
    skel = _per_frame(skeleton, vessel_mask(f, threshold), dtype=bool, frame_output=True)
    return _with_attrs(skel.transpose(*f.dims), "vessel_skeleton", f"skeleton of the vessel mask f < {threshold}", "1")


def _length(f, mask, skel) -> xr.DataArray:
    values = _per_frame(skeleton_length, skel, mask, dtype=float, dx=_spacing(f, "x"), dy=_spacing(f, "y"))
    return _frame_metric(
        values, f, "vessel_length", "vessel length (skeleton length, ends extended to the boundary)", "length unit"
    )


def _branches(f, skel) -> xr.DataArray:
    values = _per_frame(junction_count, skel, dtype=int)
    return _frame_metric(
        values, f, "branch_points", "branch points (clusters of skeleton pixels with >= 3 neighbours)", "1"
    )


def _segments(f, mask) -> xr.DataArray:
    values = _per_frame(component_count, mask, dtype=int)
    return _frame_metric(values, f, "vessel_segments", "vessel segments (8-connected components of the mask)", "1")


def vessel_length(f: xr.DataArray, threshold: float = 0.5) -> xr.DataArray:
    """Vessel length (length unit): skeleton length of the mask f < threshold (module doc)."""
    mask = vessel_mask(f, threshold)
    return _length(f, mask, vessel_skeleton(f, threshold))


def branch_points(f: xr.DataArray, threshold: float = 0.5) -> xr.DataArray:
    """Branch points (unit 1): junctions of the vessel skeleton, each counted once (module doc)."""
    return _branches(f, vessel_skeleton(f, threshold))


def vessel_segments(f: xr.DataArray, threshold: float = 0.5) -> xr.DataArray:
    """Vessel segments (unit 1): 8-connected components of the mask f < threshold."""
    return _segments(f, vessel_mask(f, threshold))


def vessel_metrics(f: xr.DataArray, threshold: float = 0.5) -> xr.Dataset:
    """vessel_length, branch_points and vessel_segments, from one mask and one skeleton."""
    mask = vessel_mask(f, threshold)
    skel = vessel_skeleton(f, threshold)
    return _merge([_length(f, mask, skel), _branches(f, skel), _segments(f, mask)])


# --- cell trajectories -------------------------------------------------------------------


def _x(position: xr.DataArray) -> xr.DataArray:
    return position.sel(axis="x", drop=True)


def _norm(vector: xr.DataArray) -> xr.DataArray:
    """Euclidean norm over ``axis`` (NaN if any component is NaN)."""
    return np.sqrt((vector**2).sum("axis", skipna=False))


def leading_x(position: xr.DataArray) -> xr.DataArray:
    """Leading x (length unit): max over cells of the x coordinate, per cell_time."""
    return _with_attrs(_x(position).max("cell"), "leading_x", "x of the most advanced cell", "length unit")


def mean_x(position: xr.DataArray) -> xr.DataArray:
    """Mean x (length unit): mean over cells of the x coordinate, per cell_time."""
    return _with_attrs(_x(position).mean("cell"), "mean_x", "mean x of the cells", "length unit")


def mean_speed(velocity: xr.DataArray) -> xr.DataArray:
    """Mean speed (length unit/time unit): mean over cells of |v|, v the recorded velocity (eq 2.1)."""
    return _with_attrs(
        _norm(velocity).mean("cell"), "mean_speed", "mean cell speed |v| (recorded velocity)", "length unit/time unit"
    )


def path_speed(position: xr.DataArray) -> xr.DataArray:
    """Path speed (length unit/time unit): mean over cells of |dx/dt|.

    dx/dt from finite differences of the positions over cell_time (second-order central in
    the interior, one-sided at the ends: ``DataArray.differentiate``); at the snapshot
    times, so it lines up with the other trajectory metrics.
    """
    if position.sizes.get("cell_time", 0) < 2:  # a run that failed before its second snapshot: no difference
        speed = xr.full_like(_norm(position).mean("cell"), np.nan)
    else:
        speed = _norm(position.differentiate("cell_time")).mean("cell")
    return _with_attrs(
        speed, "path_speed", "mean cell speed from finite differences of position", "length unit/time unit"
    )


def mean_pairwise_distance(position: xr.DataArray) -> xr.DataArray:
    """Mean pairwise distance (length unit): mean over cell pairs i < j of |x_i - x_j|."""
    other = position.rename(cell="other")
    distance = _norm(position - other).where(position["cell"] < other["other"])
    return _with_attrs(
        distance.mean(["cell", "other"]), "mean_pairwise_distance", "mean distance between two cells", "length unit"
    )


def radius_of_gyration(position: xr.DataArray) -> xr.DataArray:
    """Radius of gyration (length unit): sqrt of the mean over cells of |x_i - mean_j x_j|^2."""
    spread = ((position - position.mean("cell")) ** 2).sum("axis", skipna=False).mean("cell")
    return _with_attrs(np.sqrt(spread), "radius_of_gyration", "radius of gyration of the cells", "length unit")


def mean_distance_to(position: xr.DataArray, point=TUMOUR) -> xr.DataArray:
    """Mean distance to ``point`` (length unit): mean over cells of |x_i - point|.

    ``point`` has one coordinate per ``axis`` entry; the default is the tumour, (50, 0).
    """
    target = xr.DataArray(np.asarray(point, float), dims="axis", coords={"axis": position["axis"].values})
    distance = _norm(position - target).mean("cell")
    return _with_attrs(
        distance, "mean_distance_to_point", f"mean distance of the cells to {tuple(point)}", "length unit"
    ).assign_attrs(point=list(point))


def paired_difference(position_a: xr.DataArray, position_b: xr.DataArray) -> xr.Dataset:
    """Per-cell difference of two variants run with the same seed (paper Fig 8: ODE minus PDE).

    ``position_difference`` (length unit): |x_a - x_b|, the distance between a cell's two
    positions; ``x_difference`` (length unit): x_a - x_b, signed, of the x coordinate. Both
    per cell and cell_time, on the cell_time values the two share.
    """
    distance = _with_attrs(
        _norm(position_a - position_b),
        "position_difference",
        "distance between a cell's positions in variants a and b",
        "length unit",
    )
    x_diff = _with_attrs(
        _x(position_a) - _x(position_b), "x_difference", "x of a cell in variant a minus in b", "length unit"
    )
    return _merge([distance, x_diff])


# --- everything --------------------------------------------------------------------------


def compute_metrics(ds: xr.Dataset, threshold: float = 0.5, point=TUMOUR, pair=None) -> xr.Dataset:
    """All metrics of a run or a combined sweep dataset (their sweep dims in front).

    ``vessel_area_growth`` needs two or more snapshots, ``mean_speed`` a ``velocity``
    variable; ``pair=(dim, a, b)`` adds ``paired_difference`` of dim=a minus dim=b, e.g.
    ``("M", 0.0, 1.0)`` for ODE minus PDE.
    """
    f, position = ds["f"], ds["position"]
    parts = [vessel_area(f, threshold), vessel_metrics(f, threshold)]
    if f.sizes.get("time", 0) > 1:
        parts.append(vessel_area_growth(f, threshold))
    parts += [
        leading_x(position),
        mean_x(position),
        path_speed(position),
        mean_pairwise_distance(position),
        radius_of_gyration(position),
        mean_distance_to(position, point),
    ]
    if "velocity" in ds:
        parts.append(mean_speed(ds["velocity"]))
    if pair is not None:
        dim, a, b = pair
        parts.append(paired_difference(position.sel({dim: a}, drop=True), position.sel({dim: b}, drop=True)))
    return _merge(parts).assign_attrs(threshold=threshold)


def _signature(files, threshold: float, point) -> str:
    """What a cached metrics file was computed from: input names, mtimes, sizes; settings."""
    stats = [(p.name, p.stat().st_mtime_ns, p.stat().st_size) for p in files]
    return json.dumps({"inputs": stats, "threshold": threshold, "point": list(point)})


def cached_metrics(folder, threshold: float = 0.5, point=TUMOUR) -> xr.Dataset:
    """Metrics of every run file in ``folder`` along a ``run`` dim (the file stems), cached.

    The cache is ``folder/analysis/metrics.nc`` (beside the runs, not among them;
    written atomically by ``runfile.write_run``); it is recomputed when a run file
    is added, removed or modified, or the settings change, and rebuilt when it cannot
    be read (truncated, damaged, an attribute changed). A run file that cannot be read
    is left out with a ``CorruptRunWarning`` naming it.
    """
    folder = Path(folder)
    files = sorted(p for p in folder.glob(f"*{RUN_SUFFIX}") if not p.name.startswith("."))
    if not files:
        raise FileNotFoundError(f"no run files (*.nc) in {folder}")
    signature = _signature(files, threshold, point)
    cache = analysis_path(folder, CACHE_NAME)
    if cache.exists():
        try:
            cached = read_table(cache)
        except FolderFileError:  # truncated or damaged: a cache, rebuilt from the runs below
            cached = None
        if cached is not None and cached.attrs.get("signature") == signature:
            return cached
    computed = {}
    for p in files:
        try:
            computed[p.stem] = compute_metrics(read_run(p), threshold, point)
        except FolderFileError as err:
            warnings.warn(f"{err} (left out of the metrics)", CorruptRunWarning, stacklevel=2)
    if not computed:
        raise FileNotFoundError(f"no readable run files (*.nc) in {folder}")
    runs = xr.DataArray(list(computed), dims="run", name="run")
    metrics = xr.concat(
        list(computed.values()),
        dim=runs,
        join="outer",
        combine_attrs="drop_conflicts",
    )
    metrics.attrs["signature"] = signature
    write_run(metrics, cache)
    return metrics
