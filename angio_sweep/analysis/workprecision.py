"""Work-precision studies: the table of a finished study's runs, errors against references, ``suggest``.

The runs are the study's sweep (``sweep.study``), run by the sweep runner
like any other: resumable, a failed run kept as a result with its step and
reason. This module only reads them (``study_tables`` writes the table to the
folder's ``analysis/``).

Cost is measured inside the run: a progress callback stamps the clock at
every step (``sweep.backends.RunClock``), and the run file gets ``elapsed(time)``, the compute time from
step 0 to each field snapshot. That excludes set-up and py-pde's compilation
(10-30 s per run for its stock solvers, none for this project's cached
kernels) and gives the cost of reaching an early time from a long run.

The results table (``workprecision.nc``, and the same as ``workprecision.csv``)
has one row per planned run (dimension ``row``) and the error times
(dimension ``time``):

    role, method, stepper, solver, dt, field_dt, substeps, grid, points, dx,
    t_end, run_id, status, failure_kind, failure_reason, failure_step,
    failure_time, wall_time, solver_time, tracker_time, compile_time,
    cpu_time                                                            (row)
    compute_time, field_l2, field_max, cells_rms, vessel_area           (row, time)
    field_l2_grid, field_max_grid, cells_rms_grid, vessel_area_grid     (row, time)

``compute_time`` is wall-clock time (what a user waits; py-pde's numba
operators may use both cores on grids of 256 x 256 and more, this project's
kernels one); ``cpu_time`` is the process CPU time of the whole run's loop
(py-pde's profiler: solver + tracker), which counts every thread and is less
sensitive to other load on the machine.

Errors without a suffix are against the study's reference (finest grid and
dt: the total error); ``_grid`` ones against the same-grid reference at the
reference's dt (the time-discretisation error alone). Attributes: study,
scene, noise, reference, t_end, the convergence evidence of the reference
(``convergence_summary``) and the study file's text.

Why one module of ~580 lines: the table, its fitted orders, the convergence evidence and ``suggest`` all read the one table format defined here; the format is one concept.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import xarray as xr

from ..sweep.runfile import encoding_for, read_run
from ..sweep.atomic import write_atomic
from ..sweep.study import Study, StudyRun
from .errors import MEASURE_TEXT, MEASURE_UNITS, measure_text, run_errors

TABLE_NAME = "workprecision.nc"
CSV_NAME = "workprecision.csv"
TOTAL_NAME = "total-error.md"
TOTAL_LEVELS = (1e-2, 1e-3)
FORMAT = "angio-sweep work-precision table 1"
MUCH_LESS = 0.2  # "the last refinement changes the answer by much less than the errors charted"


def failure_kind(status: str, reason: str) -> str:
    """What a failure was, from the dataset's failure_reason (the detector's wording)."""
    if status == "completed":
        return ""
    text = reason or ""
    if "BudgetExceeded" in text:
        return "budget"
    if "non-finite" in text:
        return "non-finite"
    if "outside [" in text:
        return "band"
    if "energy" in text and "grew past" in text:
        return "energy"
    if "converge" in text or "did not reach" in text:
        return "no convergence"
    return "error"


# --- the results table ---------------------------------------------------------------------


def _stepper_name(r: StudyRun) -> tuple[str, str]:
    stepper = r.config.stepper
    return stepper.name, getattr(stepper, "solver", "")


def _grid_references(runs) -> dict[tuple, tuple[StudyRun, StudyRun | None]]:
    """{shape: (same-grid reference, its dt check)}; the reference itself on its own grid."""
    out: dict[tuple, list] = {}
    for r in runs:
        if r.role in ("reference", "grid-reference"):
            out.setdefault(r.shape, [None, None])[0] = r
        if r.role in ("reference-dt-check", "grid-reference-dt-check"):
            out.setdefault(r.shape, [None, None])[1] = r
    return {k: (v[0], v[1]) for k, v in out.items() if v[0] is not None}


class _Loader:
    """Run files read once each (the reference and each grid reference serve many rows)."""

    def __init__(self, paths: dict[str, Path], keep: set[str]):
        self.paths = paths
        self.keep = keep
        self.cache: dict[str, xr.Dataset] = {}

    def __call__(self, rid: str) -> xr.Dataset | None:
        if rid in self.cache:
            return self.cache[rid]
        path = self.paths.get(rid)
        if path is None or not Path(path).is_file():
            return None
        ds = read_run(path)
        if rid in self.keep:
            self.cache[rid] = ds
        return ds


def _completed(ds: xr.Dataset | None) -> bool:
    """A reference counts only if it completed (a failed one keeps its early snapshots, never to be used)."""
    return ds is not None and ds.attrs.get("status") == "completed"


def _row_columns(r: StudyRun, ds: xr.Dataset | None) -> dict:
    name, solver = _stepper_name(r)
    a = ds.attrs if ds is not None else {}
    status = str(a.get("status", "missing"))
    reason = str(a.get("failure_reason", ""))
    return {
        "role": r.role, "method": r.method, "stepper": name, "solver": solver,
        "stepper_json": json.dumps(r.config.stepper.model_dump(mode="json"), sort_keys=True),
        "dt": r.dt, "field_dt": r.field_dt, "substeps": r.substeps,
        "grid": "x".join(map(str, r.shape)), "points": math.prod(r.shape), "dx": r.dx, "t_end": r.t_end,
        "run_id": r.run_id, "status": status, "failure_kind": failure_kind(status, reason) if ds is not None else "",
        "failure_reason": reason, "failure_step": int(a.get("failure_step", -1)),
        "failure_time": float(a.get("failure_time", np.nan)),
        **{k: float(a.get(k, np.nan)) for k in ("wall_time", "solver_time", "tracker_time", "compile_time")},
        "cpu_time": float(a.get("solver_time", np.nan)) + float(a.get("tracker_time", np.nan)),
    }


def _compute_times(ds: xr.Dataset | None, times) -> np.ndarray:
    out = np.full(len(times), np.nan)
    if ds is None or "elapsed" not in ds:
        return out
    tv = ds["time"].values
    for k, t in enumerate(times):
        j = np.flatnonzero(np.abs(tv - t) <= 1e-9 * max(1.0, t))
        if j.size:
            out[k] = float(ds["elapsed"].values[j[0]])
    return out


def build_table(study: Study, paths: dict[str, Path]) -> xr.Dataset:
    """The results table of a work-precision study whose runs are on disk (see the module doc)."""
    runs = study.runs
    times = list(study.times)
    reference = next(r for r in runs if r.role == "reference")
    grid_refs = _grid_references(runs)
    keep = {reference.run_id} | {g.run_id for g, _ in grid_refs.values()}
    load = _Loader(paths, keep)
    ref_ds = load(reference.run_id)
    rows, errors = [], {f"{m}{s}": [] for m in MEASURE_TEXT for s in ("", "_grid")}
    compute = []
    for r in runs:
        ds = load(r.run_id)
        rows.append(_row_columns(r, ds))
        compute.append(_compute_times(ds, times))
        usable = ds is not None and ds.attrs.get("status") == "completed"
        total = run_errors(ds, ref_ds, times, study.vessel_threshold) if usable and _completed(ref_ds) else None
        grid_ref = grid_refs.get(r.shape, (None, None))[0]
        grid_ds = load(grid_ref.run_id) if grid_ref is not None else None
        local = run_errors(ds, grid_ds, times, study.vessel_threshold) if usable and _completed(grid_ds) else None
        for m in MEASURE_TEXT:
            errors[m].append(total[m] if total else np.full(len(times), np.nan))
            errors[f"{m}_grid"].append(local[m] if local else np.full(len(times), np.nan))
    table = _assemble(rows, compute, errors, times, study.vessel_threshold)
    table.attrs.update(_table_attrs(study, reference))
    summary = convergence_summary(table)
    ref_status = ref_ds.attrs.get("status") if ref_ds is not None else "missing"
    if ref_status != "completed":
        summary = f"REFERENCE {ref_status.upper()}: no total errors ({reference.grid_text}, dt = {reference.dt:g})\n" \
                  + summary
    table.attrs["convergence_summary"] = summary
    return table


def _assemble(rows: list[dict], compute, errors, times, threshold: float = 0.5) -> xr.Dataset:
    data = {}
    for key in rows[0]:
        values = [row[key] for row in rows]
        kind = object if isinstance(values[0], str) else None
        data[key] = ("row", np.asarray(values, dtype=kind))
    data["compute_time"] = (("row", "time"), np.asarray(compute, float),
                            {"long_name": "compute time to reach this time (no set-up, no compilation)", "units": "s"})
    for name, values in errors.items():
        measure = name.removesuffix("_grid")
        against = "the same-grid reference (time error)" if name.endswith("_grid") else "the reference (total error)"
        data[name] = (("row", "time"), np.asarray(values, float),
                      {"long_name": f"error of {measure_text(measure, threshold)} against {against}",
                       "units": MEASURE_UNITS[measure]})
    table = xr.Dataset(data, coords={"row": np.arange(len(rows)), "time": ("time", np.asarray(times, float))})
    table["time"].attrs.update(long_name="error time", units="time unit")
    return table


def _table_attrs(study: Study, reference: StudyRun) -> dict:
    name, solver = _stepper_name(reference)
    return {
        "format": FORMAT, "study": study.name, "scene": study.scene, "description": study.description,
        "noise": study.noise_text, "t_end": study.t_end,
        "reference": f"{name}{' ' + solver if solver else ''}, {reference.grid_text} (dx = {reference.dx:.4g}), "
                     f"dt = {reference.dt:g}",
        "reference_grid": reference.grid_text.replace(" ", ""), "reference_points": math.prod(reference.shape),
        "reference_dt": reference.dt, "a5": reference.config.params.a5,
        # the model parameters: suggest answers per parameter set, never mixing mu = 10 with mu = 100
        "params_json": json.dumps(reference.config.params.model_dump(mode="json"), sort_keys=True),
        "study_file": str(study.path), "study_text": study.text, "vessel_threshold": study.vessel_threshold,
    }


# --- reading the table: selections, fits, fronts, evidence ------------------------------------


def rows_where(table: xr.Dataset, **equal) -> np.ndarray:
    """Indices of the rows whose columns equal the given values."""
    mask = np.ones(table.sizes["row"], bool)
    for key, value in equal.items():
        mask &= table[key].values == value
    return np.flatnonzero(mask)


def charted_total(table: xr.Dataset) -> np.ndarray:
    """Method rows whose total error is measured: grids coarser than the reference's."""
    mask = (table["role"].values == "method") & (table["points"].values < table.attrs["reference_points"])
    return np.flatnonzero(mask)


def value_at(table: xr.Dataset, name: str, rows, t: float) -> np.ndarray:
    k = int(np.argmin(np.abs(table["time"].values - t)))
    return table[name].values[np.asarray(rows, dtype=np.int64), k]


def fit_order(x, y) -> float:
    """Slope of log y against log x over the finite positive points (NaN with fewer than two)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if np.count_nonzero(ok) < 2 or np.unique(x[ok]).size < 2:
        return np.nan
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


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


def _spatial_sequence(table: xr.Dataset, measure: str, t: float) -> tuple[np.ndarray, np.ndarray]:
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

    out = {"measure": measure, "time": t, "dt_change": one("reference-dt-check"),
           "grid_change": one("reference-grid-check")}
    dx, err = _spatial_sequence(table, measure, t) if measure in table else (np.array([]), np.array([]))
    out["space_dx"], out["space_error"] = [float(v) for v in dx], [float(v) for v in err]
    ratio = float(err[1] / err[0]) if err.size >= 2 and err[0] > 0 else np.nan
    out["space_ratio"] = ratio
    ref_rows = rows_where(table, role="reference")
    dx_ref = float(table["dx"].values[ref_rows[0]]) if ref_rows.size else np.nan
    order = reference_relative_order(dx[1] / dx_ref, dx[0] / dx_ref, ratio) if err.size >= 2 else np.nan
    out["space_order"] = order
    out["space_estimate"] = float(err[0] / ((dx[0] / dx_ref) ** order - 1)) if np.isfinite(order) else np.nan
    return out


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
    parts, missing = [], []
    if np.isfinite(ev["dt_change"]):
        parts.append(("dt check", ev["dt_change"]))
    else:
        missing.append("time (no dt check)")
    if np.isfinite(ev["space_estimate"]):
        parts.append(("space", ev["space_estimate"]))
    elif len(ev["space_error"]) >= 2:
        missing.append("space (no positive order fits the coarser grids' errors)")
    else:
        missing.append("space (no rate: fewer than two coarser grids)")
    text = " + ".join(f"{name} {value:.2g}" for name, value in parts)
    if missing:
        text += ("; " if text else "") + f"not measured: {', '.join(missing)}"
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
    (NaN when the error does not fall).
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
        checks = np.intersect1d(rows_where(table, grid=grid),
                                np.union1d(rows_where(table, role="grid-reference-dt-check"),
                                           rows_where(table, role="reference-dt-check")))
        change = float(value_at(table, f"{measure}_grid", checks, t)[0]) if checks.size else np.nan
        errs = value_at(table, f"{measure}_grid", np.intersect1d(methods, rows_where(table, grid=grid)), t)
        per_grid[str(grid)] = {"dt_change": change,
                               "min_time": float(np.nanmin(errs)) if np.any(np.isfinite(errs)) else np.nan}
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
    text += f", the refinement before by {ev['space_ratio']:.2g} x more (order {ev['space_order']:.2f})"
    if not np.isfinite(ev["space_estimate"]):
        return text + ": the spatial error does NOT fall: NOT converged"
    return text + f"; if that rate holds, the reference's own spatial error is about " \
                  f"{_verdict(ev['space_estimate'], ev['min_total'])}"


def _dt_verdict(change: float, smallest: float) -> str:
    if not np.isfinite(change):
        return "n/a: no completed dt-check run (check_time / check_each_grid = false, or it failed)"
    return _verdict(change, smallest)


def evidence_text(ev: dict, short: bool = False) -> str:
    """One line (short) or several: the reference's convergence at one measure and time."""
    dt = _dt_verdict(ev["dt_change"], ev["min_total"])
    if short:
        return f"reference at t = {ev['time']:g}: in dt, 2 dt_ref changes it by {dt}\nin space, {_space_text(ev)}"
    lines = [f"{ev['measure']} at t = {ev['time']:g}:",
             f"  total error: reference at 2 dt_ref changes it by {dt}",
             f"  total error: in space, {_space_text(ev)}"]
    unchecked = [grid for grid, g in ev["grids"].items() if not np.isfinite(g["dt_change"])]
    for grid, g in ev["grids"].items():
        if grid not in unchecked:
            lines.append(f"  time error on {grid}: same-grid reference at 2 dt_ref changes it by "
                         f"{_dt_verdict(g['dt_change'], g['min_time'])}")
    if unchecked:  # one line for all of them: a study without dt checks would otherwise repeat it per grid
        lines.append(f"  time error on {', '.join(unchecked)}: same-grid reference at 2 dt_ref changes it by "
                     f"{_dt_verdict(np.nan, np.nan)}")
    return "\n".join(lines)


def convergence_summary(table: xr.Dataset) -> str:
    return "\n".join(evidence_text(convergence_evidence(table, m, float(t)))
                     for t in table["time"].values for m in MEASURE_TEXT)


# --- writing and reading the table -------------------------------------------------------------


def to_frame(table: xr.Dataset):
    """The table as one pandas DataFrame, a line per (row, time)."""
    per_row = [k for k, v in table.data_vars.items() if v.dims == ("row",)]
    per_time = [k for k, v in table.data_vars.items() if v.dims == ("row", "time")]
    frame = table[per_time].to_dataframe().reset_index()
    return frame.merge(table[per_row].to_dataframe().reset_index(), on="row")[["row", *per_row, "time", *per_time]]


def write_table_files(table: xr.Dataset, out_dir, nc_name: str, csv_name: str, frame) -> tuple[Path, Path]:
    """A study table as netCDF and as CSV (``frame(table)``: a DataFrame) in ``out_dir``, each written atomically."""
    out_dir = Path(out_dir)
    # fixed-width strings, as in run files (runfile.encoding_for): variable-length ones can crash HDF5
    nc = write_atomic(out_dir / nc_name, lambda p: table.to_netcdf(p, engine="netcdf4", encoding=encoding_for(table)))
    csv = write_atomic(out_dir / csv_name, lambda p: frame(table).to_csv(p, index=False))
    return nc, csv


def read_table_file(path, fmt: str, what: str) -> xr.Dataset:
    """A study table, loaded; a ValueError naming the file if it is not of format ``fmt``."""
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            table = ds.load()
    except FileNotFoundError:
        raise
    except OSError as err:  # not netCDF at all
        raise ValueError(f"{path}: not a {what} table (cannot read it as netCDF: {err.strerror or err})") from None
    if table.attrs.get("format") != fmt:
        raise ValueError(f"{path}: not a {what} table of this version (format {table.attrs.get('format')!r})")
    return table


def write_table(table: xr.Dataset, out_dir) -> tuple[Path, Path]:
    """workprecision.nc and workprecision.csv in ``out_dir``, each written atomically."""
    return write_table_files(table, out_dir, TABLE_NAME, CSV_NAME, to_frame)


def read_table(path) -> xr.Dataset:
    return read_table_file(path, FORMAT, "work-precision")


# --- the total-error table: every method, grid and dt against the reference --------------------


def _cell(value: float) -> str:
    return "-" if not np.isfinite(value) else f"{value:.2g}"


def total_error_text(table: xr.Dataset, measures=None) -> str:
    """Markdown: per error time, one line per method row on a grid coarser than the reference (its total
    error, space and time, in each measure, and its compute time to that time), the reference's own error
    (``reference_error``), then which (grid, dt) reach each of TOTAL_LEVELS in each measure with it added."""
    measures = [m for m in (measures or MEASURE_TEXT) if m in table]
    rows = charted_total(table)
    rows = rows[np.lexsort((table["dt"].values[rows], table["points"].values[rows],
                            table["method"].values[rows].astype(str)))]
    threshold = table.attrs.get("vessel_threshold", 0.5)
    lines = [f"Total error against the reference: {table.attrs.get('reference', '?')}; "
             f"{table.attrs.get('noise', '')}."]
    for t in table["time"].values:
        lines += ["", f"t = {t:g}", "",
                  "| method | grid | dt | " + " | ".join(measure_text(m, threshold) for m in measures)
                  + " | compute time (s) | status |",
                  "|---|---|---|" + "---|" * len(measures) + "---|---|"]
        for i in rows:
            errs = [_cell(value_at(table, m, [i], t)[0]) for m in measures]
            cost = value_at(table, "compute_time", [i], t)[0]
            lines.append(f"| {table['method'].values[i]} | {table['grid'].values[i]} | {table['dt'].values[i]:g} | "
                         + " | ".join(errs) + f" | {_cell(cost)} | {table['status'].values[i]} |")
        lines += ["", "The reference's own error (the true error of each row above may differ by it):", ""]
        floors = {m: reference_error(table, m, float(t)) for m in measures}
        lines += [f"- {measure_text(m, threshold)}: {text}" for m, (_, text) in floors.items()]
        lines += ["", "Which runs reach each level, counting the reference's own error where measured:", ""]
        for m in measures:
            floor = floors[m][0] if np.isfinite(floors[m][0]) else 0.0
            for level in TOTAL_LEVELS:
                err = value_at(table, m, rows, t) + floor
                ok = [f"{table['grid'].values[i]} dt {table['dt'].values[i]:g} ({table['method'].values[i]})"
                      for i, e in zip(rows, err) if np.isfinite(e) and e <= level]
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
        picks.append({"method": str(table["method"].values[i]), "grid": str(table["grid"].values[i]),
                      "points": int(table["points"].values[i]),
                      "dt": float(table["dt"].values[i]), "dx": float(table["dx"].values[i]),
                      "error": float(e), "bound": float(b), "reference_error": floor,
                      "reference_error_text": floor_text, "compute_time": float(c),
                      "wall_time": float(table["wall_time"].values[i]), "time": t, "measure": measure})
    return sorted(picks, key=lambda p: p["compute_time"])
