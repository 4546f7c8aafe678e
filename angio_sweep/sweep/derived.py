"""Derived tables (analysis/sensitivity.nc, analysis/explore.nc) tied to the runs they were computed from.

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

from .folder import read_manifest
from .index import RunIndex
from .integrity import ATTRS_DIGEST

INPUTS_DIGEST = "angio_sweep_inputs_digest"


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
