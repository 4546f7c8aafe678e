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

A lock file is never trusted to be well formed: one that does not hold a JSON
object (binary, a list, ``null``, a truncated record) is unreadable, stale after
a minute (or ``stale_after``, if shorter) like an empty one; a pid that cannot be
one (a bool, not positive, past PID_LIMIT) is not looked up, so such a holder is
stale by age only. An mtime in the future (a clock set back, a forged file) counts
as "now" when first seen: the lock is stale once it has not changed for
``stale_after`` of this runner's own clock, so a lock can delay a run by at most
``stale_after`` but never block it.

Why not the ``filelock`` library: its ``FileLock`` rests on flock/fcntl, which
is unreliable on network file systems (the case of runners on two machines
sharing a folder), and its ``SoftFileLock`` (O_EXCL, like this) has no notion
of a stale lock, so a runner killed with kill -9 would block its runs forever.
What this module adds is exactly that: holders, heartbeats and a safe takeover.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import threading
import time
from pathlib import Path

from .integrity import NOFOLLOW, inside_folder
from .runlog import HOST, utc_now

LOCKS_DIR = ".locks"
MAX_LOCK_BYTES = 1 << 20  # a runner's record is ~200 bytes: a longer lock file is garbage, read no further
LOCK_SUFFIX = ".lock"
STALE_AFTER = 600.0
BREAK_STALE_AFTER = 60.0
# Linux's pids are below 2**22 (pid_max's ceiling), other systems' below 2**31: a larger one is no process
PID_LIMIT = 2**31
# the smallest claim timeout a runner accepts: its heartbeat beats at most once a second (runner), and a
# lock must see several beats within the timeout, else live runners take over each other's runs
MIN_STALE_AFTER = 4.0


def _finite_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def timeout_problem(seconds, name: str = "--claim-timeout", minimum: float = MIN_STALE_AFTER) -> str | None:
    """Why ``seconds`` is no claim timeout (not a finite number >= ``minimum``), or None."""
    if not _finite_number(seconds) or seconds < minimum:
        return (
            f"{name}: expected a finite number of seconds >= {minimum:g} (a claim without a heartbeat for "
            f"this long is taken over), got {seconds!r}"
        )
    return None


def checked_stale_after(seconds) -> float:
    """``seconds`` as a float; ValueError unless finite and > 0 (else every live lock would look stale, or none)."""
    if not _finite_number(seconds) or seconds <= 0:
        raise ValueError(f"stale_after: expected a finite number of seconds > 0, got {seconds!r}")
    return float(seconds)


def valid_pid(pid) -> bool:
    """Whether ``pid`` (from a lock file: any JSON value) can be a process id to look up."""
    return type(pid) is int and 0 < pid < PID_LIMIT


def pid_alive(pid: int) -> bool:
    """Whether a process of this host runs with ``pid`` (a zombie counts as dead).

    Only for ``valid_pid`` values: 0 and negative pids name process groups for ``kill``.
    """
    if not valid_pid(pid):
        raise ValueError(f"not a process id: {pid!r}")
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OSError, OverflowError):
        return False
    with contextlib.suppress(OSError, IndexError):
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[0] != "Z"
    return True


class RunLocks:
    """Per-run lock files in ``<folder>/.locks`` (see the module docstring for the policy)."""

    def __init__(self, folder: Path, stale_after: float = STALE_AFTER, runner: str | None = None):
        self.stale_after = checked_stale_after(stale_after)
        self.dir = inside_folder(folder, LOCKS_DIR)  # a symbolic link there is refused: locks stay in the folder
        self.dir.mkdir(parents=True, exist_ok=True)
        self._first_seen: dict[Path, tuple[tuple, float]] = {}  # a future mtime: when this runner first saw it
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
        """The lock's record; {} while it is being written or if it holds no JSON object; None if there is no lock."""
        try:
            fd = os.open(self.path(rid), os.O_RDONLY | NOFOLLOW)  # a planted link is garbage, never followed
        except FileNotFoundError:
            return None
        except OSError:
            return {}
        try:
            data = os.read(fd, MAX_LOCK_BYTES)
        except OSError:
            return {}
        finally:
            os.close(fd)
        try:
            record = json.loads(data)
        except (ValueError, RecursionError):  # not JSON, not UTF-8, nested past the parser
            return {}
        return record if isinstance(record, dict) else {}

    def age(self, path: Path) -> float | None:
        """Seconds since ``path`` last changed (None: it is gone); a future mtime counts from when it was first seen."""
        try:
            st = path.stat()
        except FileNotFoundError:
            self._first_seen.pop(path, None)
            return None
        now = time.time()
        age = now - st.st_mtime
        if age >= 0:
            return age
        signature = (st.st_ino, st.st_mtime_ns, st.st_size)
        seen = self._first_seen.get(path)
        if seen is None or seen[0] != signature:  # new, or changed since (a heartbeat): "now"
            seen = self._first_seen[path] = (signature, time.monotonic())
        return time.monotonic() - seen[1]

    def stale_reason(self, rid: str, holder: dict) -> str | None:
        """Why the lock no longer protects a computation, or None if its holder may still be at work."""
        age = self.age(self.path(rid))
        if age is None:
            return "released"
        pid = holder.get("pid")
        if holder.get("host") == HOST and valid_pid(pid) and holder.get("token") != self.token:
            if not pid_alive(pid):
                return f"holder pid {pid} on {HOST} is not running"
        if age > self.stale_after:
            return f"no heartbeat for {age:.0f} s (> {self.stale_after:g} s)"
        return None

    @property
    def unreadable_after(self) -> float:
        """When an empty or unreadable lock is stale: a minute, or ``stale_after`` if shorter."""
        return min(BREAK_STALE_AFTER, self.stale_after)

    def _why_stale(self, rid: str, holder: dict) -> str | None:
        """``stale_reason`` for a readable lock; age alone for an empty or unreadable one."""
        if holder:
            return self.stale_reason(rid, holder)
        # empty: its writer died between O_EXCL and write (which take microseconds); or garbage
        age = self.age(self.path(rid))
        if age is None:
            return "released"
        limit = self.unreadable_after
        return f"unreadable lock older than {limit:g} s" if age > limit else None

    def waiting_for(self, rid: str) -> str:
        """What a runner waiting for ``rid`` waits for: its holder, and when its lock counts as stale."""
        holder = self.holder(rid)
        if holder is None:
            return f"{rid}: released"
        age = self.age(self.path(rid))
        if not holder:
            limit = self.unreadable_after
            return (
                f"{rid}: an unreadable lock (.locks/{rid}{LOCK_SUFFIX}), taken over once unchanged for "
                f"{limit:g} s" + (f" ({max(0.0, limit - age):.0f} s to go)" if age is not None else "")
            )
        who = str(holder.get("runner") or f"{holder.get('host', '?')}:{holder.get('pid', '?')}")[:120]
        since = f"last heartbeat {age:.0f} s ago, " if age is not None else ""
        return f"{rid}: held by {who} ({since}taken over after {self.stale_after:g} s without one)"

    def _break(self, rid: str, holder: dict) -> bool:
        """Delete a stale lock, at most one runner at a time (through an O_EXCL '.break' file)."""
        breaker = self.dir / f"{rid}.break"
        try:
            fd = os.open(breaker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            with contextlib.suppress(FileNotFoundError):
                if (self.age(breaker) or 0.0) > self.unreadable_after:  # its breaker died mid-way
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
