"""A results folder: its manifest (sweep.json), where derived files go, and the folder read as one sweep.

``sweep_points`` says where every run of the sweep stands (cheaply: the run
index); ``open_sweep_folder`` opens every run as one dataset over the sweep's
dimensions (``api.open_sweep``). The run files themselves are ``runfile``.
"""

from __future__ import annotations

import threading
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from .._version import __version__
from .coordinate_labels import coordinate_attrs
from .folder_errors import CorruptFileError, CorruptRunWarning
from .index import RunIndex
from .integrity import ATTRS_DIGEST, MANIFEST_DIGEST, inside_folder, manifest_digest
from .invocation import INVOCATION_KEY, invocation_record
from .manifest_check import parse_manifest
from .runfile import CORRUPT, CORRUPT_KEY, UNREADABLE, open_netcdf, run_path

MANIFEST = "sweep.json"
MANIFEST_FORMAT = "angio-sweep sweep manifest 1"


# --- what a folder holds besides its runs ------------------------------------------------------

ANALYSIS_DIR = "analysis"  # derived tables: metrics, study tables
FIGURES_DIR = "figures"


def analysis_path(folder, name: str) -> Path:
    """Where a derived table of a results folder lives: beside the runs, never among them; inside the folder,
    through no symbolic link (``integrity.inside_folder``: else an ``OutsideFolderError`` naming it)."""
    return inside_folder(folder, ANALYSIS_DIR, name)


def build_manifest(experiment) -> dict:
    """What a folder's readers need without the experiment file: the design, labels and the run id at every point.

    ``coordinates``: per-point values of a points design (a study's method, dt,
    grid...). ``experiment_text``: the file itself, so that an analysis of the
    folder (a study's table) needs nothing but the folder.
    """
    sweep = experiment.sweep
    manifest = {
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
        INVOCATION_KEY: invocation_record(experiment),  # --set and --sweep (sweep.invocation)
    }
    return signed_manifest(manifest)


def signed_manifest(manifest: dict) -> dict:
    """``manifest`` with the digest of its content (``integrity.manifest_digest``), checked by ``read_manifest``:
    a changed design row, axis label or run id is refused, naming the file."""
    return {**manifest, MANIFEST_DIGEST: manifest_digest(manifest)}


def read_manifest(folder) -> dict:
    path = inside_folder(folder, MANIFEST)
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
    for run in manifest["runs"]:
        if (state := states[tuple(run["index"])]).get("status") == CORRUPT:
            warnings.warn(
                f"{run_path(folder, run['run_id'])}: skipped, counted as missing: {state.get(CORRUPT_KEY, 'damaged')} "
                "('angio-sweep run' on the folder computes it again)",
                CorruptRunWarning,
                stacklevel=2,
            )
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
    for key in ("run_id", "sweep_dims", ATTRS_DIGEST, *(f"sweep_{d}" for d in dims)):  # of one run, not the sweep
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
    opened = {index: _open_lazily(run_path(folder, rid)) for index, rid in completed}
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
    with _open_lazily(paths[completed[0][0]]) as template:
        try:
            coords = template.coords.to_dataset().load().coords
        except UNREADABLE as err:
            raise _damaged(paths[completed[0][0]], "its coordinates do not read back", err) from None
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
    try:
        with _READ_LOCK, open_netcdf(path, cache=False) as ds:
            return np.asarray(ds.variables[name][region].values)
    except UNREADABLE as err:  # damaged since it was indexed: the file named, not HDF5's bare error
        raise _damaged(
            path, f"variable {name!r} does not read back: a checksum mismatch or damaged data", err
        ) from None


def _open_lazily(path) -> xr.Dataset:
    """A completed run file opened lazily (dask chunks); a damaged one is a ``CorruptFileError`` naming it."""
    try:
        return open_netcdf(path, chunks={})
    except UNREADABLE as err:
        raise _damaged(path, "not a readable netCDF file (truncated or damaged)", err) from None


def _damaged(path, what: str, err: BaseException) -> CorruptFileError:
    """The error of a run file found damaged while a sweep is read: it names the file and what to do."""
    return CorruptFileError(
        path,
        f"{what} [{type(err).__name__}: {err}]",
        "'angio-sweep status --verify' on the folder marks it, and 'angio-sweep run' computes it again",
    )
