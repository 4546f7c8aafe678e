"""One run's labelled xarray.Dataset: fields, cells, diagnostics, status, provenance.

Layout (d = 2 shown; d = 1, 3 drop or add the spatial axis):

    f(time, x, y), H(time, x, y) if saved, c(x, y)            fields
    mass, energy, f_min, f_max, h_max, n_support, step (time)  per-snapshot diagnostics
    position, polarity, velocity (cell_time, cell, axis)       cells
    attrs: status, failure_*, wall_time, steps_taken, every resolved parameter
           (param_<name>), config_json (the whole RunConfig), provenance

Attributes are numbers or strings only (netCDF has no bool, None or dict).
"""

from __future__ import annotations

import json
import platform
import sys

import numpy as np
import xarray as xr

from ..config.schema import CONFIG_SECTIONS, RunConfig
from .params import PARAMS
from ..config.scenes import vegf_field

AXES = ("x", "y", "z")

_FIELD_ATTRS = {
    "f": {"long_name": "fibronectin concentration (1 intact matrix, 0 vessel)", "units": "1"},
    "H": {"long_name": "cell kernel H = sum_i exp(-|x - x_i|/a5)", "units": "1"},
    "c": {"long_name": "VEGF concentration", "units": "arbitrary concentration unit"},
}
_DIAG_ATTRS = {
    "mass": ("integral of f over the domain", "length unit^d"),
    "energy": ("Cahn-Hilliard energy int D/2 |grad f|^2 + f^2 (1-f)^2", "length unit^d"),
    "f_min": ("minimum of f", "1"),
    "f_max": ("maximum of f", "1"),
    "h_max": ("maximum of H", "1"),
    "n_support": ("grid points where H > 0 (within the cut-off radius)", "1"),
}


def provenance() -> dict[str, str]:
    import numba
    import pde

    from .. import __version__

    return {
        "angio_sweep_version": __version__,
        "py_pde_version": pde.__version__,
        "numpy_version": np.__version__,
        "xarray_version": xr.__version__,
        "numba_version": numba.__version__,
        "python_version": sys.version.split()[0],
        "host": platform.node(),
    }


def grid_coords(config: RunConfig) -> dict[str, np.ndarray]:
    coords = {}
    for axis, (lo, hi), n in zip(AXES, config.grid.domain, config.grid.shape):
        dx = (hi - lo) / n
        coords[axis] = lo + (np.arange(n) + 0.5) * dx
    return coords


def _attr_value(value):
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (int, float, str, np.integer, np.floating)):
        return value
    return json.dumps(value, sort_keys=True)


def config_attrs(config: RunConfig) -> dict:
    """Every resolved setting as a flat netCDF attribute, plus the whole config as JSON."""
    data = config.model_dump(mode="json")
    attrs = {"name": config.name, "scene": config.scene, "seed": config.seed, "dim": config.dim}
    for key, value in data["params"].items():
        attrs[f"param_{key}"] = value
        attrs[f"param_{key}_units"] = PARAMS[key].unit
    for section in CONFIG_SECTIONS[1:]:  # params are above, with their units
        for key, value in data[section].items():
            if value is None:
                continue
            attrs[f"{section}_{key}"] = _attr_value(value)
    attrs["config_json"] = config.to_json()
    return attrs


def build_dataset(config: RunConfig, recorder, cells, geometry, run_info: dict) -> xr.Dataset:
    d = config.dim
    space = AXES[:d]
    coords = grid_coords(config)
    dt = config.time.dt
    nf, nc = recorder.n_field, recorder.n_cell
    field_steps = recorder.field_steps[:nf]
    cell_steps = recorder.cell_steps[:nc]
    data_vars = {}
    data_vars["f"] = (("time", *space), recorder.f[:nf], _FIELD_ATTRS["f"])
    if recorder.h is not None:
        data_vars["H"] = (("time", *space), recorder.h[:nf], _FIELD_ATTRS["H"])
    mesh = np.stack(np.meshgrid(*[coords[a] for a in space], indexing="ij"), axis=-1).reshape(-1, d)
    c_values, _ = vegf_field(config.vegf, mesh)
    data_vars["c"] = (space, c_values.reshape(config.grid.shape), _FIELD_ATTRS["c"])
    for key, (long_name, units) in _DIAG_ATTRS.items():
        data_vars[key] = (("time",), recorder.diag[key][:nf], {"long_name": long_name, "units": units})
    data_vars["step"] = (("time",), field_steps.astype(np.int64), {"long_name": "steps taken", "units": "1"})
    for key, arr, long_name, units in (
        ("position", recorder.x, "cell position", "length unit"),
        ("polarity", recorder.q, "cell polarity q", "1"),
        ("velocity", recorder.v, "cell velocity dx/dt (eq 2.1) at this time", "length unit/time unit"),
    ):
        data_vars[key] = (("cell_time", "cell", "axis"), arr[:nc], {"long_name": long_name, "units": units})
    ds = xr.Dataset(
        data_vars,
        coords={
            "time": ("time", field_steps * dt, {"long_name": "time of field snapshot", "units": "time unit"}),
            "cell_time": ("cell_time", cell_steps * dt, {"long_name": "time of cell snapshot", "units": "time unit"}),
            "cell": ("cell", np.arange(config.cells.count), {"long_name": "cell index"}),
            "axis": ("axis", list(space), {"long_name": "spatial component"}),
            **{a: (a, coords[a], {"long_name": f"{a} coordinate (cell centre)", "units": "length unit"}) for a in space},
        },
    )
    attrs = config_attrs(config)
    attrs.update({k: _attr_value(v) for k, v in run_info.items()})
    attrs["h_cutoff_radius"] = cells.radius
    attrs.update(provenance())
    attrs["model"] = "Multicellular model of angiogenesis (cells + Cahn-Hilliard fibronectin), as specified in angio-sweep's docs/model.md (its departures from the paper applied)"
    ds.attrs = attrs
    return ds
