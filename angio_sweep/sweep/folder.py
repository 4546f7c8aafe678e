"""A results folder: its manifest (sweep.json), where derived files go, and the folder read as one sweep.

``sweep_points`` says where every run of the sweep stands (cheaply: the run
index); ``open_sweep_folder`` opens every run as one dataset over the sweep's
dimensions (``api.open_sweep``). The run files themselves are ``runfile``.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import xarray as xr

from .._version import __version__
from ..model.params import PARAMS
from .index import RunIndex
from .manifest_check import parse_manifest
from .runfile import ENGINE, run_path

MANIFEST = "sweep.json"
MANIFEST_FORMAT = "angio-sweep sweep manifest 1"


# --- what a folder holds besides its runs ------------------------------------------------------

ANALYSIS_DIR = "analysis"  # derived tables: metrics, study tables
FIGURES_DIR = "figures"


def analysis_path(folder, name: str) -> Path:
    """Where a derived table of a results folder lives: beside the runs, never among them."""
    return Path(folder) / ANALYSIS_DIR / name


def build_manifest(experiment) -> dict:
    """What a folder's readers need without the experiment file: the design, labels and the run id at every point.

    ``coordinates``: per-point values of a points design (a study's method, dt,
    grid...). ``experiment_text``: the file itself, so that an analysis of the
    folder (a study's table) needs nothing but the folder.
    """
    sweep = experiment.sweep
    return {
        "format": MANIFEST_FORMAT,
        "experiment": experiment.name,
        "experiment_file": str(Path(experiment.path).resolve()),
        "experiment_text": experiment.text,
        "study": experiment.study.kind if experiment.study is not None else None,
        "angio_sweep_version": __version__,
        "dims": list(sweep.dims),
        "shape": list(sweep.shape),
        "axes": sweep.axes_json(),
        "coordinates": {name: list(values) for name, values in sweep.coordinates.items()},
        "design": sweep.design,
        "runs": [{"run_id": r.run_id, "index": list(r.index), "coords": r.coords} for r in sweep.runs],
    }


def read_manifest(folder) -> dict:
    path = Path(folder) / MANIFEST
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no sweep manifest (is this a folder written by 'angio-sweep run'?)") from None
    return parse_manifest(data, path, MANIFEST_FORMAT)  # its structure and run ids checked: ValueError naming it


# --- the whole sweep as one dataset --------------------------------------------------------

SWEEP_VARIABLES = ("status", "failure_reason", "failure_step", "wall_time", "run_id")
INTEGER_FILL = -1  # integer variables (step) of failed or missing runs; floats are NaN


def _placeholder(template: xr.Dataset) -> xr.Dataset:
    """The template's variables filled with NaN (-1 for integers), lazily: a failed or missing run."""
    out = template.copy()
    for name, var in template.data_vars.items():
        fill = np.nan if var.dtype.kind == "f" else INTEGER_FILL
        out[name] = xr.full_like(var, fill)
    out.attrs = {}
    return out


def _nested(runs: dict[tuple, xr.Dataset], shape: tuple[int, ...], prefix: tuple = ()):
    if len(prefix) == len(shape):
        return runs[prefix]
    return [_nested(runs, shape, (*prefix, i)) for i in range(shape[len(prefix)])]


def _coordinate(labels: list) -> np.ndarray:
    if all(isinstance(v, int) and not isinstance(v, bool) for v in labels):
        return np.asarray(labels, dtype=np.int64)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in labels):
        return np.asarray(labels, dtype=float)
    return np.asarray([str(v) for v in labels], dtype=object)


def _sweep_variables(manifest: dict, states: dict[tuple, dict]) -> dict[str, xr.DataArray]:
    dims, shape = manifest["dims"], tuple(manifest["shape"])
    columns = {
        "status": (object, ""),
        "failure_reason": (object, ""),
        "failure_step": (np.int64, INTEGER_FILL),
        "wall_time": (float, np.nan),
        "run_id": (object, ""),
    }
    arrays = {k: np.full(shape, fill, dtype=dtype) for k, (dtype, fill) in columns.items()}
    for run in manifest["runs"]:
        index = tuple(run["index"])
        state = states[index]
        arrays["run_id"][index] = run["run_id"]
        arrays["status"][index] = (
            state.get("status", "missing") if state.get("status") in ("completed", "failed") else "missing"
        )
        arrays["failure_reason"][index] = str(state.get("failure_reason", ""))
        arrays["failure_step"][index] = int(state.get("failure_step", INTEGER_FILL))
        arrays["wall_time"][index] = float(state.get("wall_time", np.nan))
    return {k: xr.DataArray(v, dims=dims, attrs=SWEEP_VARIABLE_ATTRS[k]) for k, v in arrays.items()}


SWEEP_VARIABLE_ATTRS = {
    "status": {"long_name": "state of the run (completed, failed or missing)"},
    "failure_reason": {"long_name": "why the run failed (empty if it did not)"},
    "failure_step": {"long_name": "step at which the run failed (-1 if it did not)"},
    "wall_time": {"long_name": "wall-clock time of the run, set-up and compilation included", "units": "s"},
    "run_id": {"long_name": "run id (its result file is <run id>.nc)"},
}


def _common_attrs(datasets: list[xr.Dataset]) -> dict:
    """The attributes every completed run has with the same value (what varies is in the coordinates)."""
    first, *rest = datasets
    common = {}
    for key, value in first.attrs.items():
        if all(key in ds.attrs and _same(ds.attrs[key], value) for ds in rest):
            common[key] = value
    return common


def _same(a, b) -> bool:
    return bool(np.array_equal(a, b)) if isinstance(a, np.ndarray) or isinstance(b, np.ndarray) else a == b


# long_name (and units) of the sweep coordinates that are no parameter (those come from model.params)
_KEY_ATTRS = {
    "seed": {"long_name": "random seed"},
    "vegf": {"long_name": "VEGF profile"},
    "scene": {"long_name": "scene (initial condition and geometry)"},
    "time.dt": {"long_name": "time step", "model_unit": "time unit"},
    "time.t_end": {"long_name": "end time", "model_unit": "time unit"},
    "grid.shape": {"long_name": "grid shape (points per axis)"},
    "cells.count": {"long_name": "number of cells"},
}
_POINT_ATTRS = {  # a study's point coordinates (sweep.study.StudyRun.coordinates)
    "point": {"long_name": "point of the study's design"},
    "role": {"long_name": "role of the run in the study"},
    "method": {"long_name": "time-stepping method"},
    "dt": _KEY_ATTRS["time.dt"],
    "grid": _KEY_ATTRS["grid.shape"],
    "substeps": {"long_name": "substeps per time step"},
    "t_end": _KEY_ATTRS["time.t_end"],
}


def coordinate_attrs(name: str, keys=()) -> dict[str, str]:
    """long_name and (for numbers in a model unit) CF units of a sweep coordinate, from its axis keys.

    ``params.<p>``: the parameter table's description and unit (units "1" with
    the model unit in ``model_units``: see simulation.dataset); seed, vegf, ...:
    ``_KEY_ATTRS``; a study's point coordinates: ``_POINT_ATTRS``; else the keys.
    """
    # deferred, start-up: loads numba, scipy and pydantic (importing this module alone does not)
    from ..simulation.dataset import model_units, with_unit

    keys = tuple(keys) or (name,)
    parts = []
    for key in keys:
        param = PARAMS.get(key.removeprefix("params.")) if key.startswith("params.") else None
        if param is not None:
            parts.append(
                {
                    "long_name": with_unit(f"{param.name}: {param.description}", param.unit),
                    **model_units(param.unit, param.name),
                }
            )
        else:
            known = dict(_KEY_ATTRS.get(key) or _POINT_ATTRS.get(name) or {"long_name": f"value of {key}"})
            unit = known.pop("model_unit", None)
            parts.append(
                {
                    **known,
                    **(
                        {"long_name": with_unit(known["long_name"], unit), **model_units(unit, known["long_name"])}
                        if unit
                        else {}
                    ),
                }
            )
    if len(parts) == 1:
        return parts[0]
    return {"long_name": "; ".join(p["long_name"] for p in parts), "comment": f"a zipped axis: {', '.join(keys)}"}


def _labels(manifest: dict) -> dict:
    """The coordinates of a sweep: each axis's labels, and a points design's per-point values."""
    dims = manifest["dims"]
    coords = {
        axis["name"]: (axis["name"], _coordinate(axis["labels"]), coordinate_attrs(axis["name"], axis["keys"]))
        for axis in manifest["axes"]
    }
    coords.update(
        {
            name: (dims[0], _coordinate(values), coordinate_attrs(name))
            for name, values in (manifest.get("coordinates") or {}).items()
        }
    )
    return coords


def axis_keys(manifest: dict) -> dict[str, tuple[str, ...]]:
    """{dimension: the configuration keys its axis sets} (``params.mu`` for a dim named anything)."""
    return {axis["name"]: tuple(axis["keys"]) for axis in manifest["axes"]}


def sweep_points(folder, manifest: dict | None = None, index=None) -> xr.Dataset:
    """Where every run of a sweep folder stands, over the sweep's dimensions: cheap (the run index, else
    attributes only).

    ``status`` (completed, failed, missing), ``failure_reason``, ``failure_step``,
    ``wall_time`` and ``run_id``, with the axis labels (and a points design's
    values) as coordinates; attrs ``sweep_experiment`` and ``sweep_dims``.
    """
    folder = Path(folder)
    manifest = manifest if manifest is not None else read_manifest(folder)
    index = index if index is not None else RunIndex(folder)
    states = {tuple(run["index"]): index.status(run["run_id"]) or {"status": "missing"} for run in manifest["runs"]}
    index.try_flush()  # files it had to open are indexed for the next reader (a read-only folder: not)
    points = xr.Dataset(_sweep_variables(manifest, states)).assign_coords(_labels(manifest))
    points.attrs.update({"sweep_experiment": manifest["experiment"], "sweep_dims": " ".join(manifest["dims"])})
    return points


def open_sweep_folder(folder, manifest: dict | None = None) -> xr.Dataset:
    """All runs of a sweep folder as one dataset over the sweep's dimensions (see ``api.open_sweep``).

    Runs that share one layout (the run index says so) are stacked without being
    opened: one run is opened as the template, and each variable is one dask array
    whose blocks (a run each) read their file when computed (``_stacked``), so
    opening keeps a path per run and no graph. Runs of different layouts (a sweep
    over the grid or the end time) are aligned by ``xarray.combine_nested`` over
    every file, opened lazily.
    """
    folder = Path(folder)
    manifest = manifest if manifest is not None else read_manifest(folder)
    dims = manifest["dims"]
    index = RunIndex(folder)
    points = sweep_points(folder, manifest, index)
    completed = [
        (tuple(r["index"]), r["run_id"])
        for r in manifest["runs"]
        if points["status"].values[tuple(r["index"])] == "completed"
    ]
    if not completed:
        combined = xr.Dataset()
    else:
        entries = [index.entry(rid) for _, rid in completed]
        if all(e is not None for e in entries) and len({e["layout"] for e in entries}) == 1:
            combined = _stacked(folder, manifest, completed, entries)
        else:
            combined = _aligned(folder, manifest, completed)
    for key in ("run_id", "sweep_dims", *(f"sweep_{d}" for d in dims)):
        combined.attrs.pop(key, None)
    combined = combined.assign(points.data_vars).assign_coords(points.coords)
    combined.attrs.update(
        {
            "sweep_experiment": manifest["experiment"],
            "sweep_folder": str(folder.resolve()),
            "sweep_dims": " ".join(dims),
        }
    )
    return combined


def _aligned(folder: Path, manifest: dict, completed: list[tuple[tuple, str]]) -> xr.Dataset:
    """Every completed run opened lazily and combined with alignment (runs of different layouts)."""
    dims, shape = manifest["dims"], tuple(manifest["shape"])
    opened = {index: xr.open_dataset(run_path(folder, rid), engine=ENGINE, chunks={}) for index, rid in completed}
    template = next(iter(opened.values()))
    filler = _placeholder(template)
    runs = {tuple(r["index"]): opened.get(tuple(r["index"]), filler) for r in manifest["runs"]}
    if dims:
        combined = xr.combine_nested(
            _nested(runs, shape),
            concat_dim=list(dims),
            data_vars="all",
            coords="different",
            compat="equals",
            join="outer",
            combine_attrs="drop_conflicts",
        )  # variables keep units, long_name...
        combined = combined.transpose(*dims, ...)
    else:
        combined = runs[()].copy()
    combined.attrs = _common_attrs(list(opened.values()))
    return combined


def _stacked(folder: Path, manifest: dict, completed: list[tuple[tuple, str]], entries: list[dict]) -> xr.Dataset:
    """Completed runs of one layout stacked over the sweep's dimensions; failed and missing runs are fills.

    Each variable is one dask array over a ``_RunStack`` (``dask.array.from_array``: a single graph layer,
    its blocks (a run and a netCDF chunk of the variable) made only when computed), and all of them share
    one array of the run files' paths: what opening keeps per run is a path, whatever the variables."""
    # deferred, start-up: loads dask and scipy (importing this module alone does not)
    import dask.array as da

    # deferred, start-up: loads dask (importing this module alone does not)
    from dask.base import tokenize

    dims, shape = list(manifest["dims"]), tuple(manifest["shape"])
    paths = np.full(shape, None, dtype=object)
    for index, rid in completed:
        paths[index] = str(run_path(folder, rid))
    with xr.open_dataset(paths[completed[0][0]], engine=ENGINE, chunks={}) as template:
        coords = template.coords.to_dataset().load().coords
        layout = {
            name: (var.dims, var.shape, var.dtype, dict(var.attrs), var.chunks or tuple((n,) for n in var.shape))
            for name, var in template.data_vars.items()
        }
        attrs = dict(template.attrs)
    first = entries[0]["attrs"]
    attrs = {k: v for k, v in attrs.items() if all(e["attrs"].get(k) == first.get(k) for e in entries)}
    token = tokenize(str(folder), [rid for _, rid in completed], [e["sig"] for e in entries])
    data_vars = {}
    for name, (var_dims, var_shape, dtype, var_attrs, chunks) in layout.items():
        stack = _RunStack(paths, name, var_shape, dtype)
        array = da.from_array(
            stack,
            chunks=tuple((1,) * n for n in shape) + tuple(chunks),
            name=f"sweep-{name}-{token}",
            asarray=False,
            fancy=False,
            meta=np.empty((0,) * stack.ndim, dtype=dtype),
        )
        data_vars[name] = ((*dims, *var_dims), array, var_attrs)
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


class _RunStack:
    """One variable of every run of a sweep as an array (for ``dask.array.from_array``): indexing it with
    slices reads the runs they cover, each from its file (``_read_block``); a run without a file is its fill
    (NaN, or INTEGER_FILL for integers)."""

    def __init__(self, paths: np.ndarray, name: str, var_shape: tuple, dtype):
        self.paths, self.name, self.dtype = paths, name, np.dtype(dtype)
        self.shape = (*paths.shape, *var_shape)
        self.ndim = len(self.shape)
        self.fill = np.nan if self.dtype.kind == "f" else INTEGER_FILL

    def __getitem__(self, key) -> np.ndarray:
        key = key if isinstance(key, tuple) else (key,)
        key = (*key, *(slice(None),) * (self.ndim - len(key)))
        if not all(isinstance(k, slice) for k in key):
            raise IndexError(f"a sweep's stacked {self.name!r} is read by slices only (got {key!r})")
        n = self.paths.ndim
        region = tuple(slice(*k.indices(size)) for k, size in zip(key[n:], self.shape[n:]))
        paths = self.paths[key[:n]] if n else self.paths  # (a 0-d object array indexed by () is its element)
        out = np.full(
            paths.shape + tuple(len(range(r.start, r.stop, r.step)) for r in region), self.fill, dtype=self.dtype
        )
        for index in np.ndindex(paths.shape):
            if paths[index] is not None:
                out[index] = _read_block(paths[index], self.name, region)
        return out


_READ_LOCK = threading.Lock()  # HDF5 is not thread-safe: dask's threads open and read one file at a time


def _read_block(path: str, name: str, region: tuple) -> np.ndarray:
    """A region (a netCDF chunk, as dask asks for it) of one variable of one run file, as open_dataset decodes it."""
    with _READ_LOCK, xr.open_dataset(path, engine=ENGINE, cache=False) as ds:
        return np.asarray(ds.variables[name][region].values)
