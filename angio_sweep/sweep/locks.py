"""Run locks: ``.locks/<run id>.lock`` while a runner computes that run, so two runners never compute one run.

Before computing a run the runner creates the lock with ``os.open(O_CREAT |
O_EXCL)`` (atomic, also on NFS v3+), holding host, pid, a random token and the
time, and refreshes its mtime every ``heartbeat`` seconds while the run
computes. Another runner that finds the lock leaves the run to its holder and
comes back to it later; after locking it always re-reads the result, so a run
finished meanwhile is not computed again. A lock is stale, and is taken over,
when its holder is on this host and its pid is dead (or a zombie), or when its
mtime is older than ``stale_after`` (default 10 min: a holder on another host,
or a reused pid); an empty lock (its writer died between creating and writing
it) is stale after a minute. Taking over goes through a ``.break`` file, itself
created with O_EXCL, so that two runners never both delete a lock and then both
compute.

Why not the ``filelock`` library: its ``FileLock`` rests on flock/fcntl, which
is unreliable on network file systems (the case of runners on two machines
sharing a folder), and its ``SoftFileLock`` (O_EXCL, like this) has no notion
of a stale lock, so a runner killed with kill -9 would block its runs forever.
What this module adds is exactly that: holders, heartbeats and a safe takeover.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import threading
import time
from pathlib import Path

from .runlog import HOST, utc_now

LOCKS_DIR = ".locks"
LOCK_SUFFIX = ".lock"
STALE_AFTER = 600.0
BREAK_STALE_AFTER = 60.0


def pid_alive(pid: int) -> bool:
    """Whether a process of this host runs with ``pid`` (a zombie counts as dead)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    with contextlib.suppress(OSError, IndexError):
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[0] != "Z"
    return True


class RunLocks:
    """Per-run lock files in ``<folder>/.locks`` (see the module docstring for the policy)."""

    def __init__(self, folder: Path, stale_after: float = STALE_AFTER, runner: str | None = None):
        self.dir = Path(folder) / LOCKS_DIR
        self.dir.mkdir(parents=True, exist_ok=True)
        self.stale_after = stale_after
        self.token = secrets.token_hex(8)
        self.runner = runner or f"{HOST}:{os.getpid()}:{self.token}"
        self.held: set[str] = set()
        self._lock = threading.Lock()

    def path(self, rid: str) -> Path:
        return self.dir / f"{rid}{LOCK_SUFFIX}"

    def _create(self, rid: str) -> bool:
        try:
            fd = os.open(self.path(rid), os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        try:
            record = {"host": HOST, "pid": os.getpid(), "token": self.token, "runner": self.runner, "time": utc_now()}
            os.write(fd, json.dumps(record).encode())  # no fsync: other runners read it from the page cache (or,
            # over NFS, after close); a lock a host crash empties is stale after BREAK_STALE_AFTER
        finally:
            os.close(fd)
        with self._lock:
            self.held.add(rid)
        return True

    def holder(self, rid: str) -> dict | None:
        """The lock's record; {} while it is being written; None if there is no lock."""
        try:
            text = self.path(rid).read_text()
        except FileNotFoundError:
            return None
        except OSError:
            return {}
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            return {}

    def stale_reason(self, rid: str, holder: dict) -> str | None:
        """Why the lock no longer protects a computation, or None if its holder may still be at work."""
        try:
            age = time.time() - self.path(rid).stat().st_mtime
        except FileNotFoundError:
            return "released"
        if holder.get("host") == HOST and isinstance(holder.get("pid"), int) and holder.get("token") != self.token:
            if not pid_alive(holder["pid"]):
                return f"holder pid {holder['pid']} on {HOST} is not running"
        if age > self.stale_after:
            return f"no heartbeat for {age:.0f} s (> {self.stale_after:g} s)"
        return None

    def _why_stale(self, rid: str, holder: dict) -> str | None:
        """``stale_reason`` for a readable lock; age alone for an empty or unreadable one."""
        if holder:
            return self.stale_reason(rid, holder)
        # empty or unreadable: its writer died between O_EXCL and write (which take microseconds)
        try:
            age = time.time() - self.path(rid).stat().st_mtime
        except FileNotFoundError:
            return "released"
        return f"unreadable lock older than {BREAK_STALE_AFTER:g} s" if age > BREAK_STALE_AFTER else None

    def _break(self, rid: str, holder: dict) -> bool:
        """Delete a stale lock, at most one runner at a time (through an O_EXCL '.break' file)."""
        breaker = self.dir / f"{rid}.break"
        try:
            fd = os.open(breaker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            with contextlib.suppress(FileNotFoundError):
                if time.time() - breaker.stat().st_mtime > BREAK_STALE_AFTER:  # its breaker died mid-way
                    breaker.unlink()
            return False
        os.close(fd)
        try:
            again = self.holder(rid)
            if again is None:
                return True
            if again.get("token") == holder.get("token") and self._why_stale(rid, again):
                self.path(rid).unlink(missing_ok=True)
                return True
            return False
        finally:
            breaker.unlink(missing_ok=True)

    def try_lock(self, rid: str) -> tuple[bool, str | None]:
        """(locked, why a stale lock was taken over or None)."""
        if self._create(rid):
            return True, None
        holder = self.holder(rid)
        if holder is None:
            return self._create(rid), None
        reason = self._why_stale(rid, holder)
        if reason and self._break(rid, holder) and self._create(rid):
            return True, reason
        return False, None

    def clear_stale(self, rid: str) -> str | None:
        """Remove a stale lock on ``rid`` (its holder died after writing the result); why, or None."""
        holder = self.holder(rid)
        if holder is None:
            return None
        reason = self._why_stale(rid, holder)
        return reason if reason and self._break(rid, holder) else None

    def release(self, rid: str) -> None:
        with self._lock:
            mine = rid in self.held
            self.held.discard(rid)
        if mine and (self.holder(rid) or {}).get("token") == self.token:
            self.path(rid).unlink(missing_ok=True)

    def release_all(self) -> None:
        for rid in list(self.held):
            self.release(rid)

    def heartbeat(self) -> None:
        with self._lock:
            held = list(self.held)
        for rid in held:
            with contextlib.suppress(FileNotFoundError):
                os.utime(self.path(rid))

    def is_locked(self, rid: str) -> dict | None:
        """The live holder of a run's lock, or None (no lock, or a stale one)."""
        holder = self.holder(rid)
        if holder is None or self._why_stale(rid, holder):
            return None
        return holder or {"unreadable": True}  # being written: held all the same


class Heartbeat:
    """A daemon thread refreshing the held locks, so that a live runner's locks never look stale."""

    def __init__(self, locks: RunLocks, every: float):
        self.locks = locks
        self.every = every
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name="angio-sweep-heartbeat", daemon=True)

    def _beat(self):
        while not self._stop.wait(self.every):
            self.locks.heartbeat()

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=5)
