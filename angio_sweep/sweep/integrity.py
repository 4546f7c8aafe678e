"""What a results folder may trust of its own files: digests over what checksums do not cover, and paths
that stay inside the folder.

HDF5's Fletcher-32 checksums cover the data of a run file, not its
attributes, yet the attributes hold the run's status, its configuration, the
experiment text and its provenance. ``write_run`` therefore stores a digest of
every attribute (global and per variable, as read back: ``attrs_digest``)
in the attribute ``ATTRS_DIGEST``; ``attrs_problem`` says whether a file read
back still matches it. A file written before digests has none: it is
"unverified" (``UNVERIFIED``), readable as before, never "corrupt".

The manifest carries a digest of its content (``manifest_digest``); the run
index checks each of its lines (``sweep.index``); derived tables carry the
digest of the runs they derive from (``sweep.derived``).

Every path built from a file's content (a run id, a metric name, a label) and
every file the folder's readers and writers open by a fixed name (the run log,
the index, analysis/, figures/, the locks) goes through ``inside_folder``:
it must resolve inside the folder, through no symbolic link.

Public for the fault trials and other checks: ``attrs_digest``, ``dataset_digest``, ``attrs_problem``,
``digest_state``, ``manifest_digest``, ``manifest_digest_problem``, ``inside_folder``, ``safe_name``,
``unlink_if_link``, ``stale_temporaries``, ``remove_stale_temporaries``, and the errors
``FolderFileError``, ``CorruptFileError``, ``OutsideFolderError``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

# re-exported: one import for the callers of the checks
from .folder_errors import CorruptFileError as CorruptFileError
from .folder_errors import FolderFileError as FolderFileError
from .folder_errors import OutsideFolderError as OutsideFolderError

ATTRS_DIGEST = "angio_sweep_attrs_digest"
DIGEST_SCHEME = "blake2b-16:"  # the digest's name is part of its value: a later scheme is told apart
UNVERIFIED = "unverified"  # a file written before digests: readable, not checked
VERIFIED = "verified"

# attributes that are the file format's, not the content's (netCDF keeps the fill value with the variable)
_FORMAT_ATTRS = frozenset({"_FillValue"})


def plain(value):
    """An attribute or coordinate value as the JSON netCDF gives back: 1-element arrays are scalars, bools ints."""
    if isinstance(value, str) or (isinstance(value, (int, float)) and not isinstance(value, bool)):
        return value  # most attributes: no numpy on the runner's path
    if isinstance(value, np.generic) and value.dtype.kind in "iuf":
        return value.item()
    if isinstance(value, bytes):
        return value.decode("utf-8", errors="surrogateescape")
    arr = np.asarray(value)
    if arr.dtype.kind in "USO":
        items = [str(v) for v in arr.ravel()]
        return items[0] if arr.ndim == 0 or arr.size == 1 else items
    if arr.dtype.kind == "b":
        arr = arr.astype(np.int64)
    return arr.item() if arr.size == 1 else arr.tolist()


def attrs_digest(attrs: Mapping, variable_attrs: Mapping[str, Mapping]) -> str:
    """The digest of a dataset's attributes: the global ones but ``ATTRS_DIGEST``, and each variable's.

    Equal for a dataset in memory and the same dataset read back (``plain``: netCDF's types); one pass of
    blake2b over a canonical JSON text (a few hundred microseconds for a run's 64 KiB of experiment text).
    """
    content = {  # key order: json's sort_keys
        "attrs": {k: plain(v) for k, v in attrs.items() if k != ATTRS_DIGEST},
        "variables": {
            name: {k: plain(v) for k, v in var_attrs.items() if k not in _FORMAT_ATTRS}
            for name, var_attrs in variable_attrs.items()
        },
    }
    text = json.dumps(content, sort_keys=True, default=str, allow_nan=True)
    return DIGEST_SCHEME + hashlib.blake2b(text.encode("utf-8", errors="surrogateescape"), digest_size=16).hexdigest()


def dataset_digest(ds) -> str:
    """``attrs_digest`` of an xarray dataset (as written, or as read back with CF decoding)."""
    return attrs_digest(ds.attrs, {name: var.attrs for name, var in ds.variables.items()})


def digest_state(ds) -> tuple[str, str | None]:
    """(VERIFIED | UNVERIFIED | "corrupt", why) of a dataset read back from a file (CF decoded)."""
    stored = ds.attrs.get(ATTRS_DIGEST)
    if stored is None:
        return UNVERIFIED, None
    if not isinstance(stored, str) or not stored.startswith(DIGEST_SCHEME):
        return "corrupt", f"its attribute {ATTRS_DIGEST} is damaged ({str(stored)[:40]!r})"
    actual = dataset_digest(ds)
    if actual != stored:
        return "corrupt", (
            f"its attributes do not match their digest {ATTRS_DIGEST} (stored {stored[-12:]}, "
            f"read {actual[-12:]}): an attribute changed after the file was written"
        )
    return VERIFIED, None


def attrs_problem(ds) -> str | None:
    """Why a dataset read back from a file does not match its stored attribute digest, or None
    (a match, or no digest: a file written before digests)."""
    return digest_state(ds)[1]


# --- the manifest ----------------------------------------------------------------------------------

MANIFEST_DIGEST = "digest"


def manifest_digest(manifest: Mapping) -> str:
    """The digest of a manifest's content (every key but ``MANIFEST_DIGEST``), equal after a JSON round trip."""
    content = {k: v for k, v in manifest.items() if k != MANIFEST_DIGEST}
    text = json.dumps(content, sort_keys=True, allow_nan=True)
    return DIGEST_SCHEME + hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def manifest_digest_problem(manifest: Mapping) -> str | None:
    """Why a parsed manifest does not match its stored digest, or None (a match, or a manifest without one)."""
    stored = manifest.get(MANIFEST_DIGEST)
    if stored is None:
        return None
    if stored != manifest_digest(manifest):
        return (
            f"its content does not match its '{MANIFEST_DIGEST}' (a design row, an axis label or a run was "
            "changed after it was written)"
        )
    return None


NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)  # for opens: a link planted after a check fails (ELOOP), never followed


# --- paths ------------------------------------------------------------------------------------------


def inside_folder(folder, *parts: str) -> Path:
    """``folder / parts...``, checked: it resolves inside ``folder``, and no component below ``folder``
    (the file itself included, if present) is a symbolic link. Else ``OutsideFolderError`` naming both.

    ``parts`` come from file content (run ids, metric names, labels) or are the folder's fixed names
    (``runlog.jsonl``, ``analysis``...): a symlink planted there would send reads and writes elsewhere.
    """
    folder = Path(folder)
    parts = tuple(part for part in parts if part != "")  # "": the directory itself (analysis_path(folder, ""))
    path = folder.joinpath(*parts)
    for part in parts:
        if Path(part).is_absolute() or ".." in Path(part).parts:
            raise OutsideFolderError(f"{path}: {part!r} is not a name inside the results folder {folder}/")
    node = folder
    for name in Path(*parts).parts:
        node = node / name
        if node.is_symlink():
            raise OutsideFolderError(
                f"{node}: a symbolic link inside the results folder {folder}/ (to {os.readlink(node)}); "
                "angio-sweep reads and writes only the folder's own files: replace the link by a file or directory"
            )
    try:
        resolved, root = path.resolve(), folder.resolve()
    except (OSError, RuntimeError) as err:
        raise OutsideFolderError(f"{path}: cannot be resolved inside {folder}/ ({err})") from None
    if resolved != root and root not in resolved.parents:
        raise OutsideFolderError(f"{path}: resolves to {resolved}, outside the results folder {folder}/")
    return path


def unlink_if_link(path) -> None:
    """Remove ``path`` if it is a symbolic link (its target untouched): a writer then creates a file of its own
    there instead of writing through the link (figures, tables written by libraries that follow links)."""
    path = Path(path)
    if path.is_symlink():
        path.unlink()


def safe_name(name: str) -> str:
    """A name from file content made safe as one file name: path separators and leading dots replaced."""
    cleaned = "".join(c if c.isalnum() or c in "-_.=+," else "_" for c in str(name)).lstrip(".")
    return cleaned[:120] or "_"


# --- temporaries of killed writers ----------------------------------------------------------------

_RUN_TEMPORARY = re.compile(r"\.[0-9a-f]{16}\.nc\.tmp-")  # a run file being written (a lock guards it)
STALE_TEMPORARY = 60.0  # seconds unchanged: a live writer's temporary changes every few seconds at most


def _pid_of(name: str) -> int | None:
    """The writer's pid in a temporary's name (``atomic.temporary_name``: .<name>.tmp-<pid>-<token>)."""
    try:
        return int(name.rsplit(".tmp-", 1)[1].split("-", 1)[0])
    except (IndexError, ValueError):
        return None


def _alive(pid: int | None) -> bool:
    if pid is None or not 0 < pid < 2**31:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # someone's process: maybe a writer
    return True


def remove_stale_temporaries(*directories) -> list[Path]:
    """Remove the killed writers' temporaries (``stale_temporaries``) in ``directories`` (a results folder and
    its analysis/: ``.explore.nc.tmp-*``, ``.sweep.json.tmp-*``, ...); return those removed. Best effort (a
    read-only folder keeps them); never a live writer's."""
    removed = []
    for directory in map(Path, directories):
        if directory.is_symlink():
            continue
        for tmp in stale_temporaries(directory):
            if _RUN_TEMPORARY.match(tmp.name):  # a run file's: removed under its run's lock (``triage``)
                continue
            try:
                tmp.unlink()
            except OSError:
                continue
            removed.append(tmp)
    return removed


def stale_temporaries(directory, now: float | None = None) -> list[Path]:
    """Temporaries (``.<name>.tmp-<pid>-<token>``) in ``directory`` left by killed writers: unchanged for
    ``STALE_TEMPORARY`` seconds and their pid no live process here. A live writer's are never listed."""
    now = time.time() if now is None else now
    out = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return out
    for entry in entries:
        if not (entry.name.startswith(".") and ".tmp-" in entry.name):
            continue
        try:
            st = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if now - st.st_mtime > STALE_TEMPORARY and not _alive(_pid_of(entry.name)):
            out.append(Path(entry.path))
    return out
