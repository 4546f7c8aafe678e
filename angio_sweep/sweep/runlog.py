"""The run log: ``runlog.jsonl`` in a results folder, one JSON line per event, fsynced (but for "start").

Events: sweep-start / sweep-end / sweep-interrupted, backend-ready, start, finish
(completed), fail (the model failed: recorded in the run file), error (nothing
written), lock-taken-over, lock-cleared, manifest-replaced, reconciled.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import platform
from pathlib import Path

from .integrity import NOFOLLOW, inside_folder

RUN_LOG = "runlog.jsonl"
HOST = platform.node()


def utc_now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds")


class RunLog:
    """Append-only JSON lines; each line is one ``write`` on an O_APPEND descriptor, then fsync.

    One write per line keeps lines of concurrent runners whole on local file
    systems; a line cut by a crash is skipped by ``read_log``.
    """

    def __init__(self, folder: Path, runner: str):
        self.path = inside_folder(folder, RUN_LOG)  # a symbolic link planted there is refused, not followed
        self.runner = runner

    def append(self, event: str, *, durable: bool = True, **fields) -> None:
        """Append one event; ``durable`` False: no fsync (a line whose loss in a host crash changes nothing)."""
        record = {"time": utc_now(), "event": event, "runner": self.runner, "host": HOST, "pid": os.getpid(), **fields}
        line = (json.dumps(record, default=str) + "\n").encode()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | NOFOLLOW, 0o644)
        try:
            os.write(fd, line)
            if durable:
                os.fsync(fd)
        finally:
            os.close(fd)


def read_log(folder) -> list[dict]:
    """The events of a folder's run log, oldest first (a partial last line is skipped)."""
    path = inside_folder(folder, RUN_LOG)
    if not path.is_file():
        return []
    events = []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        with contextlib.suppress(json.JSONDecodeError):
            events.append(json.loads(line))
    return events
