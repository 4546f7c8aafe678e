"""Run files: one compressed netCDF4 file per run, written atomically, and read back (whole, lazily, its status).

A result file is either absent or complete: ``write_run`` writes to a hidden temporary name in the
target directory and renames it into place, so an interrupted run (crash, Ctrl-C, full disk) never
leaves a truncated file that a later ``run`` would mistake for a finished result.
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import xarray as xr

from . import probe
from .atomic import write_atomic
from .integrity import ATTRS_DIGEST, UNVERIFIED, CorruptFileError, dataset_digest, digest_state
from .netcdf_write import write_netcdf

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


def write_run(ds: xr.Dataset, path) -> Path:
    """Write ``ds`` to ``path`` as compressed netCDF4, atomically; return the final path.

    The file carries the digest of its attributes (``integrity.ATTRS_DIGEST``, also set in ``ds.attrs``, so
    that ``ds`` is what the file reads back as): readers find an attribute changed since (``inspect_run``).
    A full disk is an ``OSError`` (ENOSPC) like any other write error, although
    HDF5 reports it as a bare ``RuntimeError: NetCDF: HDF error``.
    """

    ds.attrs[ATTRS_DIGEST] = dataset_digest(ds)

    def write(tmp: Path) -> None:
        try:
            write_netcdf(ds, tmp, encoding_for(ds))
        except RuntimeError as err:
            if _free_bytes(tmp.parent) < ds.nbytes + CHUNK_BYTES:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp.parent)) from err  # HDF5 says no more
            raise

    final = write_atomic(path, write)
    probe.trust(final)  # as in memory: opening it needs no probe (``probe.check``)
    return final


def _free_bytes(folder: Path) -> int:
    try:
        st = os.statvfs(folder)
    except (OSError, AttributeError):  # AttributeError: no statvfs (Windows)
        return 1 << 62
    return st.f_bavail * st.f_frsize


def open_netcdf(path, **kwargs) -> xr.Dataset:
    """``xr.open_dataset(path, engine=ENGINE, **kwargs)``, once a separate process has opened this version of
    the file without crashing (``probe.check``; else ``probe.UnsafeFile``, an OSError naming what happened).
    Every reader of run files and derived tables opens them here."""
    probe.check(path)
    return xr.open_dataset(path, engine=ENGINE, **kwargs)


@contextlib.contextmanager
def open_run(path) -> Iterator[xr.Dataset]:
    """A lazily read run file, closed on exit: for looking at attributes or a slice of a large run.

    A file that cannot be opened, or whose attributes do not match their digest, is a
    ``CorruptFileError`` naming it (a ValueError), not the netCDF library's bare error."""
    path = Path(path)
    try:
        ds = open_netcdf(path)
    except FileNotFoundError:
        raise
    except UNREADABLE as err:
        raise CorruptFileError(
            path, f"not a readable netCDF file (truncated or damaged) [{type(err).__name__}: {err}]"
        ) from None
    with ds:
        try:
            problem = digest_state(ds)[1]
        except UNREADABLE as err:
            problem = f"its attributes do not read back [{type(err).__name__}: {err}]"
        if problem:
            raise CorruptFileError(path, problem)
        yield ds


def read_run(path) -> xr.Dataset:
    """The whole run file loaded into memory; the file is closed (and may be replaced) afterwards.
    A damaged file is a ``CorruptFileError`` naming it (``open_run``; a checksum mismatch too)."""
    with open_run(path) as ds:
        return loaded(ds, path)


def loaded(data, path):
    """``data.load()`` (a dataset or variable of the run file at ``path``, opened by ``open_run``); data that
    does not read back (a checksum mismatch, a damaged chunk) is a ``CorruptFileError`` naming the file."""
    try:
        return data.load()
    except UNREADABLE as err:
        raise CorruptFileError(
            path, f"its data does not read back: a checksum mismatch or damaged data [{type(err).__name__}: {err}]"
        ) from None


# --- the state of one result, cheaply ------------------------------------------------------

STATUS_ATTRS = (
    "status",
    "failure_reason",
    "failure_step",
    "wall_time",
    "steps_taken",
    "config_json",
    "started",
    "compute_time",
    "compute_cpu_time",
)


def read_status(path) -> dict | None:
    """The status attributes of a result file, or None if it is absent or unreadable.

    Through xarray, not netCDF4 directly: xarray keeps a process-wide cache of
    open netCDF4 handles, and a second, independent handle on a file that cache
    holds open (e.g. while a sweep is open lazily) can crash HDF5 when either is closed.
    Cheap (attributes only): ``check_run`` also reads the data.
    """
    path = Path(path)
    if path.is_symlink() or not path.is_file():
        return None
    try:
        with open_netcdf(path, cache=False) as ds:
            if digest_state(ds)[1] is not None:  # an attribute changed since written: no result
                return None
            return {key: ds.attrs[key] for key in STATUS_ATTRS if key in ds.attrs}
    except UNREADABLE:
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
    return inspect_run(path, verify=True)[0]


# what opening or reading a damaged netCDF file raises: netCDF4 reports an attribute it cannot read
# ("NetCDF: Can't open HDF5 attribute") as AttributeError, HDF5 a failed checksum as RuntimeError or OSError
UNREADABLE = (OSError, RuntimeError, ValueError, KeyError, AttributeError, TypeError, UnicodeError, IndexError)


def inspect_run(path, verify: bool, decode_cf: bool = True, look: Callable[[xr.Dataset], object] | None = None):
    """(status attributes, ``look(ds)``) of a result file opened once: (None, None) if it is absent.

    ``verify``: read every variable back as ``check_run`` does (a file that
    fails is ``{"status": "corrupt", ...}``, and ``look`` is not called); else
    attributes only and an unreadable file is also "corrupt". Either way the attributes are checked
    against their digest (``integrity.digest_state``): a mismatch is "corrupt", a file without one
    (written before digests) has ``"integrity": "unverified"``. ``look``: what else a caller wants of the
    open dataset (the run index's description of it).
    """
    path = Path(path)
    if path.is_symlink():  # never followed out of the folder: "corrupt", and run writes a file in its place
        return {"status": CORRUPT, CORRUPT_KEY: f"a symbolic link (to {os.readlink(path)}), not a run file"}, None
    if not path.is_file():
        return None, None
    seen = None
    try:
        data_read = probe.check(path, data=verify)  # by a separate process: it need not be read again here
        with xr.open_dataset(path, engine=ENGINE, decode_cf=decode_cf, cache=False) as ds:
            status = {key: ds.attrs[key] for key in STATUS_ATTRS if key in ds.attrs}
            integrity, problem = digest_state(ds) if decode_cf else (UNVERIFIED, None)
            if problem is not None:
                return {"status": CORRUPT, CORRUPT_KEY: problem}, None
            if integrity == UNVERIFIED and "status" in status:
                status[INTEGRITY_KEY] = UNVERIFIED
            if verify and not data_read:
                _read_every_variable(ds)
            if "status" in status and look is not None:
                seen = look(ds)
    except _Unreadable as err:
        return {CORRUPT_KEY: str(err), "status": CORRUPT}, None
    except UNREADABLE as err:
        return {
            "status": CORRUPT,
            CORRUPT_KEY: f"not a readable netCDF file (truncated or damaged) [{type(err).__name__}: {err}]",
        }, None
    if "status" not in status:
        return {"status": CORRUPT, CORRUPT_KEY: "no status attribute (not a run file of angio-sweep?)"}, None
    return status, seen


def _read_every_variable(ds: xr.Dataset) -> None:
    for name, var in ds.variables.items():
        try:
            np.asarray(var.values)
        except Exception as err:  # HDF5 reports a failed checksum as RuntimeError or OSError
            raise _Unreadable(
                f"variable {name!r} does not read back: a checksum mismatch or damaged data "
                f"[{type(err).__name__}: {err}]"
            ) from err


def file_signature(path) -> tuple[int, int, int] | None:
    """(inode, mtime_ns, size) of a file's current version, None if absent: a rename into place or a
    rewrite changes it (the runner's "written meanwhile" test, the run index's "changed behind my back").
    Of the file itself, not of what a symbolic link points to (a link put in a run's place is noticed)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


CORRUPT_KEY = "corrupt_reason"
INTEGRITY_KEY = "integrity"  # "unverified": a file without an attribute digest (written before angio-sweep 0.6)


class _Unreadable(Exception):
    pass
