"""The work-precision table of a study, built from the run files of its folder (see the package doc)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import xarray as xr

from ...sweep.runfile import read_run
from ...sweep.study import Study, StudyRun
from ..errors import MEASURE_TEXT, MEASURE_UNITS, measure_text, run_errors
from ..labels import label_table
from .orders import convergence_summary
from .table import FORMAT, failure_kind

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
        "role": r.role,
        "method": r.method,
        "stepper": name,
        "solver": solver,
        "stepper_json": json.dumps(r.config.stepper.model_dump(mode="json"), sort_keys=True),
        "dt": r.dt,
        "field_dt": r.field_dt,
        "substeps": r.substeps,
        "grid": "x".join(map(str, r.shape)),
        "points": math.prod(r.shape),
        "dx": r.dx,
        "t_end": r.t_end,
        "run_id": r.run_id,
        "status": status,
        "failure_kind": failure_kind(status, reason) if ds is not None else "",
        "failure_reason": reason,
        "failure_step": int(a.get("failure_step", -1)),
        "failure_time": float(a.get("failure_time", np.nan)),
        **{k: float(a.get(k, np.nan)) for k in ("wall_time", "solver_time", "tracker_time", "compile_time")},
        "cpu_time": float(
            a.get("compute_cpu_time", float(a.get("solver_time", np.nan)) + float(a.get("tracker_time", np.nan)))
        ),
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
        summary = (
            f"REFERENCE {ref_status.upper()}: no total errors ({reference.grid_text}, dt = {reference.dt:g})\n"
            + summary
        )
    table.attrs["convergence_summary"] = summary
    return table


def _assemble(rows: list[dict], compute, errors, times, threshold: float = 0.5) -> xr.Dataset:
    data = {}
    for key in rows[0]:
        values = [row[key] for row in rows]
        kind = object if isinstance(values[0], str) else None
        data[key] = ("row", np.asarray(values, dtype=kind))
    data["compute_time"] = (
        ("row", "time"),
        np.asarray(compute, float),
        {"long_name": "compute time to reach this time (no set-up, no compilation)", "units": "s"},
    )
    for name, values in errors.items():
        measure = name.removesuffix("_grid")
        against = "the same-grid reference (time error)" if name.endswith("_grid") else "the reference (total error)"
        data[name] = (
            ("row", "time"),
            np.asarray(values, float),
            {
                "long_name": f"error of {measure_text(measure, threshold)} against {against}",
                "units": MEASURE_UNITS[measure],
            },
        )
    table = xr.Dataset(data, coords={"row": np.arange(len(rows)), "time": ("time", np.asarray(times, float))})
    table["time"].attrs.update(long_name="error time", units="time unit")
    return label_table(table)  # every column labelled, units in the run files' scheme (analysis.labels)


def _table_attrs(study: Study, reference: StudyRun) -> dict:
    name, solver = _stepper_name(reference)
    return {
        "format": FORMAT,
        "study": study.name,
        "scene": study.scene,
        "description": study.description,
        "noise": study.noise_text,
        "t_end": study.t_end,
        "reference": f"{name}{' ' + solver if solver else ''}, {reference.grid_text} (dx = {reference.dx:.4g}), "
        f"dt = {reference.dt:g}",
        "reference_grid": reference.grid_text.replace(" ", ""),
        "reference_points": math.prod(reference.shape),
        "reference_dt": reference.dt,
        "a5": reference.config.params.a5,
        # the model parameters: suggest answers per parameter set, never mixing mu = 10 with mu = 100
        "params_json": json.dumps(reference.config.params.model_dump(mode="json"), sort_keys=True),
        "study_file": str(study.path),
        "study_text": study.text,
        "vessel_threshold": study.vessel_threshold,
        "smoke": int(study.smoke),  # a pipeline check: suggest marks an answer from it
    }
