"""Run files on disk: stable run ids and atomic, compressed netCDF4 writes.

A result file is either absent or complete: ``write_run`` writes to a hidden
temporary name in the target directory and renames it into place, so an
interrupted run (crash, Ctrl-C, full disk) never leaves a truncated file that a
later ``run`` would mistake for a finished result.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import xarray as xr

from . import __version__
from .config import RunConfig

ENGINE = "netcdf4"
COMPRESSION = {"zlib": True, "complevel": 4, "shuffle": True}
CHUNK_BYTES = 1 << 20  # HDF5's default chunk cache per variable is 1 MiB: keep each chunk within it


def run_id(config: RunConfig) -> str:
    """16 hex chars of sha256(package version + canonical config JSON).

    The version is part of the identity because a new release may change the
    numerics: its results must not be mistaken for (and skipped as) old ones.
    """
    digest = hashlib.sha256(f"angio-sweep {__version__}\n{config.to_json()}".encode())
    return digest.hexdigest()[:16]


def _chunks(var: xr.Variable) -> tuple[int, ...]:
    """Whole trailing dimensions, as many leading records (snapshots) as fit in CHUNK_BYTES.

    Readers mostly want one snapshot at a time (a frame of f, the cells at one
    time), so a chunk never splits a snapshot and never spans many of them.
    """
    record_bytes = var.dtype.itemsize * int(np.prod(var.shape[1:], dtype=np.int64))
    records = max(1, min(var.shape[0], CHUNK_BYTES // max(record_bytes, 1)))
    return (records, *var.shape[1:])


def encoding_for(ds: xr.Dataset) -> dict[str, dict]:
    """netCDF4 encoding: zlib + shuffle for float arrays, stored as-is (no fill value, no packing)."""
    encoding = {}
    for name, var in ds.variables.items():
        if var.dtype.kind != "f" or var.ndim == 0 or 0 in var.shape:
            continue
        encoding[name] = {**COMPRESSION, "chunksizes": _chunks(var), "_FillValue": None}
    return encoding


def _fsync_path(path: Path) -> None:
    """Flush a file's (or, on POSIX, a directory's) contents to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_run(ds: xr.Dataset, path) -> Path:
    """Write ``ds`` to ``path`` atomically; return the final path.

    The temporary file lives in the same directory, because ``os.replace`` is
    only atomic within one file system.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")
    try:
        ds.to_netcdf(tmp, engine=ENGINE, format="NETCDF4", encoding=encoding_for(ds))
        _fsync_path(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if os.name == "posix":
        _fsync_path(path.parent)  # make the rename itself durable
    return path


@contextlib.contextmanager
def open_run(path) -> Iterator[xr.Dataset]:
    """A lazily read run file, closed on exit: for looking at attributes or a slice of a large run."""
    with xr.open_dataset(Path(path), engine=ENGINE) as ds:
        yield ds


def read_run(path) -> xr.Dataset:
    """The whole run file loaded into memory; the file is closed (and may be replaced) afterwards."""
    with open_run(path) as ds:
        return ds.load()
