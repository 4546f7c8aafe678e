"""Run files on disk: stable run ids and atomic, compressed netCDF4 writes.

A result file is either absent or complete: ``write_run`` writes to a hidden
temporary name in the target directory and renames it into place, so an
interrupted run (crash, Ctrl-C, full disk) never leaves a truncated file that a
later ``run`` would mistake for a finished result.
"""

from __future__ import annotations

import contextlib
import errno
import json
import numbers
import os
import secrets
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import xarray as xr

from .. import __version__

ENGINE = "netcdf4"
COMPRESSION = {"zlib": True, "complevel": 4, "shuffle": True}
CHECKSUM = {"fletcher32": True}  # on every array variable: see encoding_for
CHUNK_BYTES = 1 << 20  # HDF5's default chunk cache per variable is 1 MiB: keep each chunk within it


RUN_SUFFIX = ".nc"


def run_path(folder, rid: str) -> Path:
    """Where run ``rid`` of a results folder lives: the one rule for run-file names."""
    return Path(folder) / f"{rid}{RUN_SUFFIX}"


def _chunks(var: xr.Variable) -> tuple[int, ...]:
    """Whole trailing dimensions, as many leading records (snapshots) as fit in CHUNK_BYTES.

    Readers mostly want one snapshot at a time (a frame of f, the cells at one
    time), so a chunk never splits a snapshot and never spans many of them.
    """
    record_bytes = var.dtype.itemsize * int(np.prod(var.shape[1:], dtype=np.int64))
    records = max(1, min(var.shape[0], CHUNK_BYTES // max(record_bytes, 1)))
    return (records, *var.shape[1:])


def encoding_for(ds: xr.Dataset) -> dict[str, dict]:
    """netCDF4 encoding: a Fletcher-32 checksum on every array variable; zlib + shuffle for float arrays,
    stored as-is (no fill value, no packing); strings as fixed-width UTF-8 characters.

    The checksum (HDF5's fletcher32 filter, which needs chunked storage: float
    arrays get ``_chunks``, the others netCDF's default chunks) makes a flipped
    or lost byte in the data an error when it is read, instead of a wrong
    number: ``check_run`` reads every variable once to find such files.

    Strings not as variable-length strings, netCDF4's default: HDF5 crashes (segfault)
    when a file with a variable-length string variable is opened again while a
    lazily opened handle on it is alive and another handle has been closed,
    which is what reading a single run beside an open sweep does.
    """
    encoding = {}
    for name, var in ds.variables.items():
        if var.ndim == 0 or 0 in var.shape:  # HDF5 cannot chunk (nor so checksum) a scalar or an empty array
            if var.dtype.kind in "USO":
                encoding[name] = {"dtype": "S1"}
            continue
        if var.dtype.kind in "US" or (var.dtype.kind == "O" and isinstance(var.values.flat[0], str)):
            encoding[name] = {"dtype": "S1", **CHECKSUM}
        elif var.dtype.kind == "f":
            encoding[name] = {**COMPRESSION, **CHECKSUM, "chunksizes": _chunks(var), "_FillValue": None}
        else:
            encoding[name] = dict(CHECKSUM)
    return encoding


def _fsync_path(path: Path) -> None:
    """Flush a file's (or, on POSIX, a directory's) contents to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def temporary_name(path: Path) -> Path:
    """A hidden temporary beside ``path`` (the same file system, so that the rename is atomic)."""
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")


def write_atomic(path, write: Callable[[Path], None], *, durable: bool = True) -> Path:
    """Write a file through ``write(temporary)`` and a rename: readers see the old file or the new, never half.

    The one atomic writer of the project (run files, the manifest, tables, the
    metrics cache). ``durable``: fsync the file and the directory, so that the
    rename itself survives a crash.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    try:
        write(tmp)
        if durable:
            _fsync_path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):  # frees the space even if a writer left a handle open (HDF5 on ENOSPC)
            os.truncate(tmp, 0)
        tmp.unlink(missing_ok=True)
        raise
    if durable and os.name == "posix":
        _fsync_path(path.parent)
    return path


class ResultsWriteError(OSError):
    """A write into a results folder failed (full disk, no permission): the message names the folder.

    Raised by the sweep runner, which stops: a full disk fails every later write
    too. What was written before is intact; the failed file was never renamed
    into place (``write_atomic`` removes its temporary).
    """

    def __init__(self, folder, what: str, error: BaseException):
        self.folder, self.what, self.error = Path(folder), what, error
        cause = getattr(error, "strerror", None) or str(error)
        self.reason = f"cannot write {what} in the results folder {self.folder}/: {cause}"
        super().__init__(getattr(error, "errno", None), self.reason)

    def __str__(self) -> str:
        return f"{self.reason}; the sweep stopped (the results written before are intact, no partial file is left)"


def write_run(ds: xr.Dataset, path) -> Path:
    """Write ``ds`` to ``path`` as compressed netCDF4, atomically; return the final path.

    A full disk is an ``OSError`` (ENOSPC) like any other write error, although
    HDF5 reports it as a bare ``RuntimeError: NetCDF: HDF error``.
    """
    def write(tmp: Path) -> None:
        try:
            write_netcdf(ds, tmp, encoding_for(ds))
        except RuntimeError as err:
            if _free_bytes(tmp.parent) < ds.nbytes + CHUNK_BYTES:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp.parent)) from err  # HDF5 says no more
            raise

    return write_atomic(path, write)


def write_netcdf(ds: xr.Dataset, path, encoding: dict[str, dict]) -> None:
    """Write ``ds`` to ``path`` as ``ds.to_netcdf(path, engine="netcdf4", format="NETCDF4", encoding=encoding)``
    does (the same variables, dimensions, attributes, types, chunks, filters and fill values), in a third of its time.

    The variables go through xarray's own CF encoding (``_encoded``); what differs is the writing: xarray
    defines a variable and writes its data before defining the next, so netCDF-C leaves and re-enters
    define mode, rewriting the HDF5 metadata, once per variable (and goes through its file manager at
    every call). Here every dimension, variable and attribute is defined first and the data is written
    after, in one pass. ``tests/sweep/test_storage.py`` compares a file of each writer at the HDF5 level.
    """
    import netCDF4

    _check_attrs(ds)
    variables, attrs = _encoded(ds, encoding)
    nc = netCDF4.Dataset(path, mode="w", clobber=True, diskless=False, persist=False, format="NETCDF4")
    try:
        for key, value in attrs.items():
            if _is_list_of_strings(value):
                nc.setncattr_string(key, value)
            else:
                nc.setncattr(key, value)
        sizes: dict[str, int] = {}
        for var in variables.values():
            sizes |= var.sizes
        for dim, size in sizes.items():
            nc.createDimension(dim, size)
        pending = []
        for name, var in variables.items():
            var_attrs = dict(var.attrs)
            fill_value = var_attrs.pop("_FillValue", None)
            nc_var = nc.createVariable(name, _nc4_datatype(var), var.dims, fill_value=fill_value,
                                       **_create_args(name, var.encoding))
            nc_var.setncatts(var_attrs)
            nc_var.set_auto_maskandscale(False)  # the data is encoded already (as xarray writes it)
            nc_var.set_auto_chartostring(False)
            pending.append((nc_var, var))
        for nc_var, var in pending:
            nc_var[...] = np.asarray(var.values)
    finally:
        nc.close()


_CREATE_DEFAULTS = {"zlib": False, "complevel": 4, "shuffle": True, "fletcher32": False, "contiguous": False,
                    "chunksizes": None, "endian": "native", "least_significant_digit": None}


def _create_args(name: str, encoding: dict) -> dict:
    """netCDF4 ``createVariable`` keywords from a variable's encoding, with xarray's defaults."""
    encoding = {k: v for k, v in encoding.items() if k not in ("source", "original_shape", "_FillValue")}
    unknown = set(encoding) - set(_CREATE_DEFAULTS)
    if unknown:
        raise ValueError(f"unexpected encoding for variable {name!r}: {sorted(unknown)} "
                         f"(write_netcdf takes {sorted(_CREATE_DEFAULTS)})")
    return {**_CREATE_DEFAULTS, **encoding}


def _nc4_datatype(var: xr.Variable) -> np.dtype:
    if var.dtype.kind not in "iufcS":
        raise ValueError(f"unsupported dtype for a netCDF4 variable: {var.dtype}")
    return var.dtype


def _is_list_of_strings(value) -> bool:
    arr = np.asarray(value)
    return arr.dtype.kind in "US" and arr.size > 1


_ATTR_TYPES = (str, numbers.Number, np.ndarray, np.number, list, tuple, bytes)


def _check_attrs(ds: xr.Dataset) -> None:
    """The attribute names and types netCDF takes (xarray's check before writing: bool is a Number there too)."""
    for attrs in (ds.attrs, *(var.attrs for var in ds.variables.values())):
        for key, value in attrs.items():
            if not isinstance(key, str) or not key:
                raise ValueError(f"invalid attribute name {key!r}: a non-empty string is needed in a netCDF file")
            if not isinstance(value, _ATTR_TYPES):
                raise TypeError(f"invalid value for attribute {key!r}: {value!r} (a netCDF attribute is a number, "
                                "a string, an array or a list of them)")


def _encoded(ds: xr.Dataset, encoding: dict[str, dict]) -> tuple[dict[str, xr.Variable], dict]:
    """The variables and attributes of ``ds`` encoded as ``to_netcdf`` encodes them for netCDF4: CF (fill
    values, coordinates attributes, times), no object dtype, native byte order, strings as characters."""
    from xarray import conventions
    from xarray.backends.common import ensure_dtype_not_object
    from xarray.coding.strings import CharacterArrayCoder, EncodedStringCoder

    variables, attrs = conventions.encode_dataset_coordinates(ds)
    for name, enc in encoding.items():
        variables[name].encoding = dict(enc)
    variables, attrs = conventions.cf_encoder(variables, attrs)
    out = {}
    for name, var in variables.items():
        var = ensure_dtype_not_object(var, name=name)
        if var.dtype.byteorder not in "=|":
            var = xr.Variable(var.dims, var.values.astype(var.dtype.newbyteorder("=")), var.attrs,
                              {k: v for k, v in var.encoding.items() if k != "endian"})
        for coder in (EncodedStringCoder(allows_unicode=True), CharacterArrayCoder()):
            var = coder.encode(var, name=name)
        if "dtype" in var.encoding:  # xarray's netCDF4 writer: only str (variable-length strings) is left here
            raise ValueError(f"variable {name!r}: encoding dtype {var.encoding['dtype']!r} is not written by "
                             "write_netcdf (strings are written as characters: dtype 'S1')")
        out[name] = var
    return out, attrs


def _free_bytes(folder: Path) -> int:
    try:
        st = os.statvfs(folder)
    except (OSError, AttributeError):  # AttributeError: no statvfs (Windows)
        return 1 << 62
    return st.f_bavail * st.f_frsize


@contextlib.contextmanager
def open_run(path) -> Iterator[xr.Dataset]:
    """A lazily read run file, closed on exit: for looking at attributes or a slice of a large run."""
    with xr.open_dataset(Path(path), engine=ENGINE) as ds:
        yield ds


def read_run(path) -> xr.Dataset:
    """The whole run file loaded into memory; the file is closed (and may be replaced) afterwards."""
    with open_run(path) as ds:
        return ds.load()


# --- the state of one result, cheaply ------------------------------------------------------

STATUS_ATTRS = ("status", "failure_reason", "failure_step", "wall_time", "steps_taken", "config_json", "started",
                "compute_time", "compute_cpu_time")


def read_status(path) -> dict | None:
    """The status attributes of a result file, or None if it is absent or unreadable.

    Through xarray, not netCDF4 directly: xarray keeps a process-wide cache of
    open netCDF4 handles, and a second, independent handle on a file that cache
    holds open (e.g. while a sweep is open lazily) can crash HDF5 when either is closed.
    Cheap (attributes only): ``check_run`` also reads the data.
    """
    path = Path(path)
    if not path.is_file():
        return None
    try:
        with xr.open_dataset(path, engine=ENGINE, decode_cf=False) as ds:
            return {key: ds.attrs[key] for key in STATUS_ATTRS if key in ds.attrs}
    except (OSError, RuntimeError, ValueError):
        return None


CORRUPT = "corrupt"


def check_run(path) -> dict | None:
    """A result file's status attributes after reading all of its data once; None if it is absent.

    A file that cannot be opened (truncated, not netCDF) or whose data fails to
    read (a Fletcher-32 checksum mismatch, a damaged chunk) comes back as
    ``{"status": "corrupt", "corrupt_reason": ...}``: it is no result, and
    ``run`` computes it again. The cost is one read of the file (a decompression),
    one variable at a time; files written before checksums (angio-sweep < 0.2)
    are only checked for readability.
    """
    return inspect_run(path, verify=True, decode_cf=False)[0]


def inspect_run(path, verify: bool, decode_cf: bool = True, look: Callable[[xr.Dataset], object] | None = None):
    """(status attributes, ``look(ds)``) of a result file opened once: (None, None) if it is absent.

    ``verify``: read every variable back as ``check_run`` does (a file that
    fails is ``{"status": "corrupt", ...}``, and ``look`` is not called); else
    attributes only and an unreadable file is also "corrupt". ``look``: what
    else a caller wants of the open dataset (the run index's description of it).
    """
    path = Path(path)
    if not path.is_file():
        return None, None
    seen = None
    try:
        with xr.open_dataset(path, engine=ENGINE, decode_cf=decode_cf, cache=False) as ds:
            status = {key: ds.attrs[key] for key in STATUS_ATTRS if key in ds.attrs}
            if verify:
                _read_every_variable(ds)
            if "status" in status and look is not None:
                seen = look(ds)
    except _Unreadable as err:
        return {CORRUPT_KEY: str(err), "status": CORRUPT}, None
    except (OSError, RuntimeError, ValueError, KeyError) as err:
        return {"status": CORRUPT, CORRUPT_KEY: f"not a readable netCDF file (truncated or damaged) "
                                               f"[{type(err).__name__}: {err}]"}, None
    if "status" not in status:
        return {"status": CORRUPT, CORRUPT_KEY: "no status attribute (not a run file of angio-sweep?)"}, None
    return status, seen


def _read_every_variable(ds: xr.Dataset) -> None:
    for name, var in ds.variables.items():
        try:
            np.asarray(var.values)
        except Exception as err:  # HDF5 reports a failed checksum as RuntimeError or OSError
            raise _Unreadable(f"variable {name!r} does not read back: a checksum mismatch or damaged data "
                              f"[{type(err).__name__}: {err}]") from err


def file_signature(path) -> tuple[int, int, int] | None:
    """(inode, mtime_ns, size) of a file's current version, None if absent: a rename into place or a
    rewrite changes it (the runner's "written meanwhile" test, the run index's "changed behind my back")."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


CORRUPT_KEY = "corrupt_reason"


class _Unreadable(Exception):
    pass


# --- the sweep manifest ------------------------------------------------------------------

MANIFEST = "sweep.json"
MANIFEST_FORMAT = "angio-sweep sweep manifest 1"


def write_json_atomic(path, data) -> Path:
    """Write JSON to ``path`` atomically."""
    def dump(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1, sort_keys=False)
            fh.write("\n")

    return write_atomic(path, dump)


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
    from .manifest_check import parse_manifest

    path = Path(folder) / MANIFEST
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no sweep manifest (is this a folder written by 'angio-sweep run'?)") \
            from None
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
        "status": (object, ""), "failure_reason": (object, ""), "failure_step": (np.int64, INTEGER_FILL),
        "wall_time": (float, np.nan), "run_id": (object, ""),
    }
    arrays = {k: np.full(shape, fill, dtype=dtype) for k, (dtype, fill) in columns.items()}
    for run in manifest["runs"]:
        index = tuple(run["index"])
        state = states[index]
        arrays["run_id"][index] = run["run_id"]
        arrays["status"][index] = state.get("status", "missing") if state.get("status") in (
            "completed", "failed") else "missing"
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
    the model unit in ``model_units``: see model.dataset); seed, vegf, ...:
    ``_KEY_ATTRS``; a study's point coordinates: ``_POINT_ATTRS``; else the keys.
    """
    from ..model.dataset import model_units, with_unit
    from ..model.params import PARAMS

    keys = tuple(keys) or (name,)
    parts = []
    for key in keys:
        param = PARAMS.get(key.removeprefix("params.")) if key.startswith("params.") else None
        if param is not None:
            parts.append({"long_name": with_unit(f"{param.name}: {param.description}", param.unit),
                          **model_units(param.unit, param.name)})
        else:
            known = dict(_KEY_ATTRS.get(key) or _POINT_ATTRS.get(name) or {"long_name": f"value of {key}"})
            unit = known.pop("model_unit", None)
            parts.append({**known, **({"long_name": with_unit(known["long_name"], unit),
                                       **model_units(unit, known["long_name"])} if unit else {})})
    if len(parts) == 1:
        return parts[0]
    return {"long_name": "; ".join(p["long_name"] for p in parts), "comment": f"a zipped axis: {', '.join(keys)}"}


def _labels(manifest: dict) -> dict:
    """The coordinates of a sweep: each axis's labels, and a points design's per-point values."""
    dims = manifest["dims"]
    coords = {axis["name"]: (axis["name"], _coordinate(axis["labels"]), coordinate_attrs(axis["name"], axis["keys"]))
              for axis in manifest["axes"]}
    coords.update({name: (dims[0], _coordinate(values), coordinate_attrs(name))
                   for name, values in (manifest.get("coordinates") or {}).items()})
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
    from .index import RunIndex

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
    from .index import RunIndex

    folder = Path(folder)
    manifest = manifest if manifest is not None else read_manifest(folder)
    dims = manifest["dims"]
    index = RunIndex(folder)
    points = sweep_points(folder, manifest, index)
    completed = [(tuple(r["index"]), r["run_id"]) for r in manifest["runs"]
                 if points["status"].values[tuple(r["index"])] == "completed"]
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
    combined.attrs.update({"sweep_experiment": manifest["experiment"], "sweep_folder": str(folder.resolve()),
                           "sweep_dims": " ".join(dims)})
    return combined


def _aligned(folder: Path, manifest: dict, completed: list[tuple[tuple, str]]) -> xr.Dataset:
    """Every completed run opened lazily and combined with alignment (runs of different layouts)."""
    dims, shape = manifest["dims"], tuple(manifest["shape"])
    opened = {index: xr.open_dataset(run_path(folder, rid), engine=ENGINE, chunks={}) for index, rid in completed}
    template = next(iter(opened.values()))
    filler = _placeholder(template)
    runs = {tuple(r["index"]): opened.get(tuple(r["index"]), filler) for r in manifest["runs"]}
    if dims:
        combined = xr.combine_nested(_nested(runs, shape), concat_dim=list(dims), data_vars="all",
                                     coords="different", compat="equals", join="outer",
                                     combine_attrs="drop_conflicts")  # variables keep units, long_name...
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
    import dask.array as da
    from dask.base import tokenize

    dims, shape = list(manifest["dims"]), tuple(manifest["shape"])
    paths = np.full(shape, None, dtype=object)
    for index, rid in completed:
        paths[index] = str(run_path(folder, rid))
    with xr.open_dataset(paths[completed[0][0]], engine=ENGINE, chunks={}) as template:
        coords = template.coords.to_dataset().load().coords
        layout = {name: (var.dims, var.shape, var.dtype, dict(var.attrs), var.chunks or tuple((n,) for n in var.shape))
                  for name, var in template.data_vars.items()}
        attrs = dict(template.attrs)
    first = entries[0]["attrs"]
    attrs = {k: v for k, v in attrs.items() if all(e["attrs"].get(k) == first.get(k) for e in entries)}
    token = tokenize(str(folder), [rid for _, rid in completed], [e["sig"] for e in entries])
    data_vars = {}
    for name, (var_dims, var_shape, dtype, var_attrs, chunks) in layout.items():
        stack = _RunStack(paths, name, var_shape, dtype)
        array = da.from_array(stack, chunks=tuple((1,) * n for n in shape) + tuple(chunks), name=f"sweep-{name}-{token}",
                              asarray=False, fancy=False, meta=np.empty((0,) * stack.ndim, dtype=dtype))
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
        out = np.full(paths.shape + tuple(len(range(r.start, r.stop, r.step)) for r in region), self.fill,
                      dtype=self.dtype)
        for index in np.ndindex(paths.shape):
            if paths[index] is not None:
                out[index] = _read_block(paths[index], self.name, region)
        return out


_READ_LOCK = threading.Lock()  # HDF5 is not thread-safe: dask's threads open and read one file at a time


def _read_block(path: str, name: str, region: tuple) -> np.ndarray:
    """A region (a netCDF chunk, as dask asks for it) of one variable of one run file, as open_dataset decodes it."""
    with _READ_LOCK, xr.open_dataset(path, engine=ENGINE, cache=False) as ds:
        return np.asarray(ds.variables[name][region].values)
