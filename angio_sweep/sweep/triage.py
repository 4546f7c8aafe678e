"""What a results folder holds for a sweep before it runs: the results that stand and the runs to compute;
and, while it runs, a result that appeared meanwhile (another runner's)."""

from __future__ import annotations

import collections
import contextlib
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .index import RunIndex, same_config
from .locks import LOCKS_DIR, RunLocks
from .options import RunOutcome, SweepOptions
from .plan import PlannedRun
from .progress import Progress
from .runfile import CORRUPT, CORRUPT_KEY, RUN_SUFFIX, file_signature, read_status, run_path
from .runlog import read_log


@dataclass
class Triage:
    """What triage found: the runs to compute, the results kept, and what the runner needs of it later."""

    todo: list[PlannedRun] = field(default_factory=list)
    kept: list[RunOutcome] = field(default_factory=list)
    notes: list[tuple[str, dict]] = field(default_factory=list)  # log events, written once the backend is ready
    seen: dict[str, tuple | None] = field(default_factory=dict)  # run id -> its file's signature at triage
    strays: dict[str, list[Path]] = field(default_factory=dict)  # run id -> temporaries of killed writers


def triage(
    folder: Path, runs, options: SweepOptions, index: RunIndex, locks: Callable[[], RunLocks], progress: Progress
) -> Triage:
    """Count the results that stand (the index, else read back whole: ``check_run``) and the runs to compute.

    Writes nothing (but for clearing a dead runner's lock on a finished run):
    its log events wait in ``notes`` until the backend is ready. ``locks``:
    the folder's run locks, asked for only if the folder has locks.
    """
    found = Triage()
    logged = {e.get("run_id") for e in read_log(folder) if e.get("event") in ("finish", "fail", "reconciled")}
    found.strays = temporaries(folder)
    if options.verify:  # damage that kept a file's size and mtime: the index's entries are not believed
        index.forget(planned.run_id for planned in runs)
    has_locks = (folder / LOCKS_DIR).is_dir()
    for planned in runs:
        path = run_path(folder, planned.run_id)
        found.seen[planned.run_id] = file_signature(path)
        status = index.status(planned.run_id, verify=True)  # the index, else the file read back whole
        if status is not None and status.get("status") == CORRUPT:
            found.notes.append(
                ("corrupt", {"run_id": planned.run_id, "coords": planned.coords, "reason": status[CORRUPT_KEY]})
            )
            progress.print(f"corrupt result {path.name} ({status[CORRUPT_KEY]}): it will be computed again")
        if kept(status, planned, options):
            if has_locks and (reason := locks().clear_stale(planned.run_id)):  # killed after its rename
                found.notes.append(("lock-cleared", {"run_id": planned.run_id, "reason": reason}))
            if planned.run_id not in logged:  # killed between its rename and its log line
                found.notes.append(
                    (
                        "reconciled",
                        {
                            "run_id": planned.run_id,
                            "coords": planned.coords,
                            "status": status.get("status"),
                            "wall_time": status.get("wall_time"),
                            "failure_reason": status.get("failure_reason", ""),
                            "failure_step": status.get("failure_step", -1),
                            "reason": "a result in the folder without a finish line in the run log",
                        },
                    )
                )
            result = outcome(planned, folder, status, skipped=True)
            found.kept.append(result)
            progress.counted(result)
        else:
            found.todo.append(planned)
    return found


def done_meanwhile(folder: Path, planned: PlannedRun, seen: dict) -> RunOutcome | None:
    """A result that appeared since triage (another runner's; ``seen``: triage's file signatures), else None."""
    path = run_path(folder, planned.run_id)
    status = read_status(path)
    if status is None or not same_config(status, planned.config.to_json()):
        return None
    fresh = file_signature(path) != seen.get(planned.run_id)  # written since triage: by another runner
    if fresh:  # unchanged since triage: triage's verdict (e.g. corrupt, or failed with retry_failed) stands
        return outcome(planned, folder, status, by_other=True)
    return None


def kept(status: dict | None, planned: PlannedRun, options: SweepOptions) -> bool:
    """Whether an existing result stands (it is this configuration's, and not to be redone)."""
    if status is None or not same_config(status, planned.config.to_json()) or options.overwrite:
        return False
    return status.get("status") == "completed" or (status.get("status") == "failed" and not options.retry_failed)


def outcome(planned: PlannedRun, folder: Path, status: dict, **extra) -> RunOutcome:
    return RunOutcome(
        run_id=planned.run_id,
        path=run_path(folder, planned.run_id),
        status=str(status.get("status", "error")),
        wall_time=float(status.get("wall_time", math.nan)),
        label=planned.label,
        failure_reason=str(status.get("failure_reason", "")),
        compute_time=float(status.get("compute_time", math.nan)),
        **extra,
    )


def temporaries(folder: Path) -> dict[str, list[Path]]:
    """{run id: its run files' temporaries in the folder} (``atomic.temporary_name``), from one listing."""
    found: dict[str, list[Path]] = collections.defaultdict(list)
    marker = f"{RUN_SUFFIX}.tmp-"
    with contextlib.suppress(OSError):  # no folder yet
        with os.scandir(folder) as entries:
            for entry in entries:
                if entry.name.startswith(".") and marker in entry.name:
                    found[entry.name[1 : entry.name.index(marker)]].append(Path(entry.path))
    return found
