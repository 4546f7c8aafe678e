"""Derived tables (analysis/: sensitivity.nc, explore.nc, metrics.nc, a study's table): read back checked
(``read_table``), and tied to the runs they were computed from.

A table carries ``INPUTS_DIGEST``: the digest of the folder's manifest and of every run's attribute digest
(``integrity.ATTRS_DIGEST``, from the run index: no file is opened for runs it describes). A run computed
again, added or removed since changes it, so a reader of the table (``plot``) finds it stale
(``stale_problem``) instead of drawing what the runs no longer say. A table without the attribute (written
before it) is read as before.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import xarray as xr

from .folder import read_manifest
from .index import RunIndex
from .integrity import ATTRS_DIGEST, CorruptFileError
from .runfile import read_run

INPUTS_DIGEST = "angio_sweep_inputs_digest"

# netCDF's default fill value of doubles and floats: what a read gives where a chunk is missing from the file
# (a damaged chunk index), although write_run stores no fill value (``encoding_for``)
_NETCDF_FILLS = (9.969209968386869e36, np.float32(9.96921e36))


def read_table(path, remedy: str = "") -> xr.Dataset:
    """A derived table (analysis/*.nc: sensitivity, explore, metrics, a study's) loaded whole, checked:
    its digest (``read_run``) and no netCDF fill value in its float data. Else ``CorruptFileError`` naming it,
    with ``remedy`` (the command that writes it again)."""
    try:
        ds = read_run(path)
    except CorruptFileError as err:
        raise CorruptFileError(path, err.reason, remedy) from None
    for name, var in ds.variables.items():
        if var.dtype.kind == "f" and var.size and np.isin(var.values, _NETCDF_FILLS).any():
            raise CorruptFileError(
                path,
                f"variable {name!r} holds netCDF's fill value where data was written (a damaged chunk index)",
                remedy,
            )
    return ds


def inputs_digest(folder, manifest: dict | None = None) -> str:
    """The digest of what a folder's derived tables derive from: its manifest and each run's attributes."""
    folder = Path(folder)
    manifest = manifest if manifest is not None else read_manifest(folder)
    index = RunIndex(folder)
    runs = []
    for run in manifest["runs"]:
        rid = run["run_id"]
        status = index.status(rid) or {}
        entry = index.entry(rid)
        if entry is None:  # absent or unreadable
            runs.append([rid, status.get("status", "missing")])
        else:  # an old file without a digest: its status attributes stand for it
            runs.append([rid, entry["attrs"].get(ATTRS_DIGEST) or json.dumps(entry["status"], sort_keys=True)])
    index.try_flush()
    content = json.dumps({"manifest": manifest.get("digest") or manifest["runs"], "runs": runs}, sort_keys=True)
    return hashlib.blake2b(content.encode(), digest_size=16).hexdigest()


def stamp(table, folder, manifest: dict | None = None):
    """``table`` with the digest of its inputs (``INPUTS_DIGEST``), to be written."""
    table.attrs[INPUTS_DIGEST] = inputs_digest(folder, manifest)
    return table


def stale_problem(table, folder) -> str | None:
    """Why a derived table no longer matches the runs of its folder, or None (it does, or it has no digest)."""
    stored = table.attrs.get(INPUTS_DIGEST)
    if stored is None:
        return None
    if stored != inputs_digest(folder):
        return "stale: the folder's runs or its manifest changed since it was written"
    return None
