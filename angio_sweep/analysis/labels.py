"""Long names and units of the analysis tables' columns, in the run files' scheme (``simulation.dataset``).

Every variable and coordinate of a table gets a ``long_name``; a quantity in a
model unit carries it in the long_name (``dt [time unit]``) and ``model_units``,
with no ``units`` (dimensionless to CF: the model is nondimensional); pure
numbers have none either; timings keep ``units = "s"``. So xarray's own plots
of a table read like those of a run file.
"""

from __future__ import annotations

import xarray as xr

from ..simulation.dataset import with_unit

TIME, LENGTH = "time unit", "length unit"

COLUMNS: dict[str, tuple[str, str]] = {  # name: (long_name, unit)
    "row": ("row of the table (a run of the study)", ""),
    "time": ("time of the measure", TIME),
    "role": ("role of the run in the study", ""),
    "method": ("time-stepping method", ""),
    "stepper": ("stepper", ""),
    "solver": ("py-pde solver", ""),
    "stepper_json": ("the stepper's settings (JSON)", ""),
    "dt": ("time step", TIME),
    "field_dt": ("time step of the field (dt / substeps)", TIME),
    "substeps": ("field steps per time step", ""),
    "grid": ("grid (points per axis)", ""),
    "points": ("grid points", ""),
    "dx": ("grid spacing", LENGTH),
    "t_end": ("end time of the run", TIME),
    "run_id": ("run id (its result file is <run id>.nc)", ""),
    "status": ("state of the run (completed, failed or missing)", ""),
    "failure_kind": ("kind of failure (blow-up, budget, solver...)", ""),
    "failure_reason": ("why the run failed (empty if it did not)", ""),
    "failure_step": ("step at which the run failed (-1 if it did not)", ""),
    "failure_time": ("time at which the run failed", TIME),
    "wall_time": ("wall-clock time of the run, set-up and compilation included", "s"),
    "solver_time": ("py-pde's solver time (its profiler)", "s"),
    "tracker_time": ("py-pde's tracker time (its profiler: the cells, records, checks)", "s"),
    "compile_time": ("numba's compilation during the run", "s"),
    "cpu_time": ("process CPU time of the run's steps (no set-up, no compilation)", "s"),
    "compute_time": ("compute time to this time (no set-up, no compilation)", "s"),
    "dt_limit": ("explicit Euler stability limit at H = 1", TIME),
    "dt_over_limit": ("field dt over the explicit Euler limit", ""),
}


def label_table(table: xr.Dataset) -> xr.Dataset:
    """``table`` with every variable and coordinate labelled (``COLUMNS``, else its name) and its units in the
    run files' scheme; in place, and returned."""
    for name, var in table.variables.items():
        long_name, unit = COLUMNS.get(name, ("", ""))
        attrs = var.attrs
        units = attrs.pop("units", "")
        unit = units if units not in ("", "1") else unit
        if unit == "s":
            attrs["units"] = "s"
            attrs.setdefault("long_name", long_name or name)
            continue
        text = attrs.get("long_name") or long_name or str(name).replace("_", " ")
        attrs["long_name"] = text if not unit or text.endswith(f"[{unit}]") else with_unit(text, unit)
        if unit:
            attrs["model_units"] = unit
    return table
