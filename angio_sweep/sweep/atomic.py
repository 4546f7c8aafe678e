"""Atomic writes: a file appears whole by a rename, or not at all.

``write_atomic`` is the one atomic writer of the project (run files, the
manifest, the run index, tables, the metrics cache).
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from collections.abc import Callable
from pathlib import Path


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


def write_json_atomic(path, data) -> Path:
    """Write JSON to ``path`` atomically."""

    def dump(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1, sort_keys=False)
            fh.write("\n")

    return write_atomic(path, dump)
