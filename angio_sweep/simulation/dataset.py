"""One run's labelled xarray.Dataset: fields, cells, diagnostics, status, provenance.

Layout (d = 2 shown; d = 1 drops y, d = 3 adds z in front: (time, z, y, x)):

    f(time, y, x), H(time, y, x) if saved, c(y, x)            fields
    mass, energy, f_min, f_max, h_max, n_support, step (time)  per-snapshot diagnostics
    position, polarity, velocity (cell_time, cell, axis)       cells
    attrs: status, failure_*, wall_time, steps_taken, every resolved parameter
           (param_<name>), config_json (the whole RunConfig), provenance

Fields are stored (y, x), the order of CF and of xarray's plotting: ``ds.f.sel(time=30).plot()``
draws x horizontally. Readers select dimensions by name (``f.transpose("y", "x")``),
never by position.

CF-1.10 (``Conventions``): ``title``, ``history``, ``axis`` (X, Y, Z on the grid
coordinates, T on time and cell_time) and a ``long_name`` on every variable and
coordinate. The units scheme: the model is nondimensional, so its quantities are
dimensionless numbers to CF, which need no ``units`` (CF 3.1: a variable without
one is dimensionless); the time coordinates, which CF requires to have one
(4.4), get ``units = "1"``. A quantity with a model dimension (a length, a time,
a rate) says it in its long_name, ``x coordinate (cell centre) [length unit]``,
so that xarray's plots label it so, in ``comment`` and, machine-readable, in
``model_units`` (e.g. "length unit", "1/time unit", the parameter table's
spelling). Timings are in seconds (``units = "s"``). No ``standard_name``: CF's
standard names (time, projection_x_coordinate...) require physical units, which
a nondimensional model does not have.

Attributes are numbers or strings only (netCDF has no bool, None or dict).
"""

from __future__ import annotations

import datetime
import json
import platform
import sys

import numba
import numpy as np
import xarray as xr

from .._version import __version__
from ..config.schema import CONFIG_SECTIONS, RunConfig
from ..model.params import PARAMS
from .inputs import vegf_field

AXES = ("x", "y", "z")
CF_AXIS = {"x": "X", "y": "Y", "z": "Z"}
CONVENTIONS = "CF-1.10"
LENGTH, TIME = "length unit", "time unit"


def model_units(unit: str, what: str = "", d_core: float = PARAMS["d_core"].default) -> dict[str, str]:
    """CF attributes of a quantity in the model's unit ``unit`` (the parameter table's spelling).

    Nothing for a pure number; else ``model_units`` and a ``comment`` saying which
    model unit. No ``units``: to CF these are dimensionless (see the module docstring).
    """
    if unit in ("", "1"):
        return {}
    scale = f" (a cell diameter, d_core, is {d_core:g} length units)" if LENGTH in unit else ""
    return {"model_units": unit, "comment": f"{what or 'value'} in the model's nondimensional units: {unit}{scale}"}


def with_unit(long_name: str, unit: str) -> str:
    """``long_name [unit]`` for a quantity in a model unit (how xarray's plots show a ``units``), else as is."""
    return long_name if unit in ("", "1") else f"{long_name} [{unit}]"


_FIELD_ATTRS = {
    "f": {"long_name": "fibronectin f (1 intact matrix, 0 vessel)"},
    "H": {"long_name": "cell kernel H = sum_i exp(-|x - x_i|/a5)"},
    "c": {
        "long_name": "VEGF concentration c (arbitrary scale)",
        "comment": "VEGF concentration on an arbitrary scale (the model is linear in its gradient)",
    },
}
_DIAG_ATTRS = {
    "mass": ("integral of f over the domain", f"{LENGTH}^d"),
    "energy": ("Cahn-Hilliard energy int D/2 |grad f|^2 + f^2 (1-f)^2", f"{LENGTH}^d"),
    "f_min": ("minimum of f", "1"),
    "f_max": ("maximum of f", "1"),
    "h_max": ("maximum of H", "1"),
    "n_support": ("grid points where H > 0 (within the cut-off radius)", "1"),
}


def provenance() -> dict[str, str]:
    # deferred, start-up: loads py-pde, scipy and tqdm (importing this module alone does not)
    import pde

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


def _yx(values: np.ndarray, d: int, lead: int) -> np.ndarray:
    """An array indexed [lead dims..., x, y, z] reordered to [lead dims..., z, y, x] (the stored order)."""
    order = (*range(lead), *reversed(range(lead, lead + d)))
    return np.ascontiguousarray(np.transpose(values, order))


def build_dataset(config: RunConfig, recorder, cells, geometry, run_info: dict) -> xr.Dataset:
    d = config.dim
    space = AXES[:d]
    stored = tuple(reversed(space))  # (y, x): see the module docstring
    coords = grid_coords(config)
    dt = config.time.dt
    nf, nc = recorder.n_field, recorder.n_cell
    field_steps = recorder.field_steps[:nf]
    cell_steps = recorder.cell_steps[:nc]
    spatial = f"^{d}"
    d_core = config.params.d_core

    def units(unit: str, what: str) -> dict[str, str]:
        return model_units(unit, what, d_core)

    data_vars = {}
    data_vars["f"] = (("time", *stored), _yx(recorder.f[:nf], d, 1), _FIELD_ATTRS["f"])
    if recorder.h is not None:
        data_vars["H"] = (("time", *stored), _yx(recorder.h[:nf], d, 1), _FIELD_ATTRS["H"])
    mesh = np.stack(np.meshgrid(*[coords[a] for a in space], indexing="ij"), axis=-1).reshape(-1, d)
    c_values, _ = vegf_field(config.vegf, mesh)
    data_vars["c"] = (stored, _yx(c_values.reshape(config.grid.shape), d, 0), _FIELD_ATTRS["c"])
    for key, (long_name, unit) in _DIAG_ATTRS.items():
        unit = unit.replace("^d", spatial if d > 1 else "")
        data_vars[key] = (
            ("time",),
            recorder.diag[key][:nf],
            {"long_name": with_unit(long_name, unit), **units(unit, long_name)},
        )
    data_vars["step"] = (("time",), field_steps.astype(np.int64), {"long_name": "steps taken"})
    for key, arr, long_name, unit in (
        ("position", recorder.x, "cell position", LENGTH),
        ("polarity", recorder.q, "cell polarity q", "1"),
        ("velocity", recorder.v, "cell velocity dx/dt (eq 2.1) at this time", f"{LENGTH}/{TIME}"),
    ):
        data_vars[key] = (
            ("cell_time", "cell", "axis"),
            arr[:nc],
            {"long_name": with_unit(long_name, unit), **units(unit, long_name)},
        )
    time_attrs = {"axis": "T", "units": "1", **units(TIME, "time")}  # CF requires units on a time coordinate
    ds = xr.Dataset(
        data_vars,
        coords={
            "time": ("time", field_steps * dt, {"long_name": "time of field snapshot, in time units", **time_attrs}),
            "cell_time": (
                "cell_time",
                cell_steps * dt,
                {"long_name": "time of cell snapshot, in time units", **time_attrs},
            ),
            "cell": ("cell", np.arange(config.cells.count), {"long_name": "cell index"}),
            "axis": ("axis", list(space), {"long_name": "spatial component (of position, polarity, velocity)"}),
            **{
                a: (
                    a,
                    coords[a],
                    {
                        "long_name": with_unit(f"{a} coordinate (cell centre)", LENGTH),
                        "axis": CF_AXIS[a],
                        **units(LENGTH, f"{a} coordinate"),
                    },
                )
                for a in space
            },
        },
    )
    attrs = {"Conventions": CONVENTIONS}
    attrs.update(config_attrs(config))
    attrs.update({k: _attr_value(v) for k, v in run_info.items()})
    attrs["h_cutoff_radius"] = cells.radius
    attrs.update(provenance())
    attrs["model"] = (
        "Multicellular model of angiogenesis (cells + Cahn-Hilliard fibronectin), as specified in angio-sweep's docs/model.md (its departures from the paper applied)"
    )
    attrs["title"] = (
        f"angio-sweep run {config.name}: scene {config.scene}, seed {config.seed}, "
        f"{'x'.join(map(str, config.grid.shape))} grid, t_end {config.time.t_end:g}"
    )
    now = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    attrs["history"] = f"{now} angio-sweep {attrs['angio_sweep_version']} run"
    attrs["source"] = f"angio-sweep {attrs['angio_sweep_version']} (py-pde {attrs['py_pde_version']})"
    ds.attrs = attrs
    return ds
