"""Stability maps: short runs of each method over a (dt, grid) map, bounded or failed.

Each point is ``study.steps`` steps of the scene (runs of the study's sweep, so a rerun resumes). A run is stable if it
completes: the simulator's checks (``[checks]``: f within a band around
[0, 1], finite values, energy below a growth factor) held at every step (the
band) and at every recorded snapshot (energy; snapshots every tenth of the
run). A failure is recorded with its detection step and kind (non-finite,
band, energy, no convergence, budget) and the map goes on.

The theoretical limit drawn with the map is that of explicit Euler at H = 1,
``config.explicit_dt_limit`` (from ``model.solvers.explicit_h_limit``): the
largest dt with dt H (M D rho^2 + 2 M rho + mu) <= 2. H peaks at about 1 at a
cell and is below 1 between grid points, so an explicit solver may survive
somewhat above the line; far above it, it must fail.

The table (``stability.nc`` / ``stability.csv``) has one row per point:
method, stepper, solver, dt, field_dt, substeps, grid, dx, steps, run_id,
status, stable, failure_kind, failure_step, failure_time, failure_reason,
compute_time, dt_limit (the explicit Euler limit at this dx) and
dt_over_limit (field dt / dt_limit).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..config.steppers import explicit_dt_limit, field_dt_limit
from ..sweep.runfile import open_run, read_status
from ..sweep.study import Study, StudyRun
from .labels import label_table
from .workprecision import failure_kind, read_table_file, write_table_files

TABLE_NAME = "stability.nc"
CSV_NAME = "stability.csv"
FORMAT = "angio-sweep stability table 1"


def euler_limit(config, dx=None) -> float:
    """Largest stable explicit Euler field dt at H = 1 on ``config``'s grid (or at spacing ``dx``)."""
    p = config.params
    spacing = config.grid.spacing if dx is None else [dx] * config.dim
    return explicit_dt_limit("euler", spacing, p.D, p.M, p.mu)


def limit_curve(dx, D: float, M: float, mu: float, dim: int = 2, solver: str = "euler") -> np.ndarray:
    """dt_max(dx) of a py-pde solver (config.LIMITED_SOLVERS) at H = 1 (equal spacing on every axis), for the map's line."""
    return np.array([field_dt_limit(solver, [h] * dim, D, M, mu) for h in np.asarray(dx, float)])


def _row(r: StudyRun, path: Path) -> dict:
    status = read_status(path) or {"status": "missing"}
    st = str(status.get("status", "missing"))
    reason = str(status.get("failure_reason", ""))
    compute = np.nan
    if st != "missing":
        with open_run(path) as ds:
            if "elapsed" in ds and ds.sizes.get("time", 0):
                compute = float(ds["elapsed"].values[-1])
            failure_time = float(ds.attrs.get("failure_time", np.nan))
    else:
        failure_time = np.nan
    stepper = r.config.stepper
    limit = euler_limit(r.config)
    return {
        "method": r.method,
        "stepper": stepper.name,
        "solver": getattr(stepper, "solver", ""),
        "dt": r.dt,
        "field_dt": r.field_dt,
        "substeps": r.substeps,
        "grid": "x".join(map(str, r.shape)),
        "dx": r.dx,
        "steps": r.config.time.steps,
        "run_id": r.run_id,
        "status": st,
        "stable": st == "completed",
        "failure_kind": failure_kind(st, reason) if st != "missing" else "missing",
        "failure_step": int(status.get("failure_step", -1)),
        "failure_time": failure_time,
        "failure_reason": reason,
        "compute_time": compute,
        "dt_limit": limit,
        "dt_over_limit": r.field_dt / limit,
    }


def build_table(study: Study, paths: dict[str, Path]) -> xr.Dataset:
    rows = [_row(r, paths[r.run_id]) for r in study.runs]
    data = {}
    for key in rows[0]:
        values = [row[key] for row in rows]
        data[key] = ("row", np.asarray(values, dtype=object if isinstance(values[0], str) else None))
    table = xr.Dataset(data, coords={"row": np.arange(len(rows))})
    table["dt_limit"].attrs.update(
        long_name="explicit Euler stability limit at H = 1 (config.explicit_dt_limit)", units="time unit"
    )
    table["compute_time"].attrs.update(long_name="compute time of the run (no set-up, no compilation)", units="s")
    label_table(table)  # every column labelled, units in the run files' scheme
    config = study.runs[0].config
    table.attrs.update(
        {
            "format": FORMAT,
            "study": study.name,
            "scene": study.scene,
            "description": study.description,
            "steps": study.steps,
            "noise": study.noise_text,
            "study_file": str(study.path),
            "study_text": study.text,
            "checks": f"f in [{config.checks.f_lower:g}, {config.checks.f_upper:g}] every {config.checks.check_every} "
            f"step(s); energy below {config.checks.energy_growth:g} x max(|E0|, 1) at each snapshot",
            "param_D": config.params.D,
            "param_M": config.params.M,
            "param_mu": config.params.mu,
            "dim": config.dim,
        }
    )
    return table


def write_table(table: xr.Dataset, out_dir) -> tuple[Path, Path]:
    return write_table_files(table, out_dir, TABLE_NAME, CSV_NAME, lambda t: t.to_dataframe().reset_index())


def read_table(path) -> xr.Dataset:
    return read_table_file(path, FORMAT, "stability")


def outcome(table: xr.Dataset, method: str) -> dict[tuple[str, float], str]:
    """{(grid, dt): "stable" or the failure kind} of one method."""
    rows = np.flatnonzero(table["method"].values == method)
    return {
        (str(table["grid"].values[i]), float(table["dt"].values[i])): "stable"
        if bool(table["stable"].values[i])
        else str(table["failure_kind"].values[i])
        for i in rows
    }
