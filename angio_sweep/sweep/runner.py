"""Running a sweep: serially, on local dask processes or on a dask.distributed cluster; resumable.

A results folder holds::

    <run id>.nc     one file per run, written atomically (storage.write_run): complete or absent
    sweep.json      the manifest: axes, labels and the run id at every point (storage.build_manifest)
    runlog.jsonl    one JSON line per event (sweep start/end, run start/finish/fail/error), fsynced
    .claims/        <run id>.claim while a runner computes that run

Resume. A run whose file exists with status "completed" is never recomputed; a
"failed" one is kept (it is a result: the model blew up, with its reason and
step) unless ``retry_failed``; ``overwrite`` recomputes everything. Run ids hash
the fully resolved configuration and the package version, so a changed file
gives new ids and old results are neither reused nor mixed in (they stay in the
folder, outside the manifest). Because files appear only by an atomic rename
and are named by their configuration, a sweep killed at any moment (kill -9 of
every process) and run again ends with the same files as an uninterrupted one;
stray temporary files of the killed writer are removed when the run is next claimed.

Claims. Before computing a run the runner creates ``.claims/<id>.claim`` with
``os.open(O_CREAT | O_EXCL)`` (atomic, also on NFS v3+), holding host, pid,
a random token and the time, and refreshes its mtime every ``heartbeat`` seconds
while the run computes. Another runner that finds the claim leaves the run to
its holder and comes back to it later; after claiming it always re-reads the
result, so a run finished meanwhile is not computed again. A claim is stale,
and is taken over, when its holder is on this host and its pid is dead (or a
zombie), or when its mtime is older than ``stale_after`` (default 10 min: a
holder on another host, or a reused pid); an empty claim (its writer died
between creating and writing it) is stale after a minute. Taking over goes through a
``.break`` file, itself created with O_EXCL, so that two runners never both
delete a claim and then both compute. The folder must be shared by every
runner (that is what makes two runners, or a runner on each of two machines,
safe); dask workers need not see it: they compute and return the dataset, and
only the runner (the dask client) writes files.

Dask. Locally (the default, all cores) the runner starts a LocalCluster of
worker processes with one thread each; given ``--scheduler ADDRESS`` it submits
to that cluster instead and changes nothing else. Workers there need
``angio_sweep`` importable (the same version: run ids hash it) and, for speed,
``distributed.nanny.pre-spawn-environ`` without ``MALLOC_TRIM_THRESHOLD_``
(see ``WORKER_ENVIRON``). A worker that dies takes its run with it: the run is
reported as an error, nothing is written, and the next invocation runs it again.
"""

from __future__ import annotations

import collections
import contextlib
import datetime
import json
import logging
import math
import os
import platform
import queue
import secrets
import sys
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .plan import PlannedRun
from .provenance import sweep_attrs
from .storage import MANIFEST, build_manifest, read_status, write_json_atomic, write_run

_logger = logging.getLogger(__name__)

RUN_LOG = "runlog.jsonl"
CLAIMS = ".claims"
STALE_AFTER = 600.0
BREAK_STALE_AFTER = 60.0
PROGRESS_TOPIC = "angio-sweep-progress"
HOST = platform.node()
CONNECT_TIMEOUT = "10s"


# The environment of local dask workers: dask's default without MALLOC_TRIM_THRESHOLD_=65536, which
# fixes glibc's trim (and so its mmap) threshold: every large numpy temporary of a step is then mapped
# and unmapped anew, which makes a run ~35% slower. One thread per worker: no BLAS/OpenMP threads.
WORKER_ENVIRON = {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1}


@contextlib.contextmanager
def _worker_environ():
    """Spawn local workers with ``WORKER_ENVIRON``.

    A nanny copies its pre-spawn environment into this process's ``os.environ``
    (children inherit it from there), so one earlier default LocalCluster in the
    process would pass MALLOC_TRIM_THRESHOLD_ on; it is taken out while ours spawn.
    """
    import dask

    saved = os.environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    try:
        with dask.config.set({"distributed.nanny.pre-spawn-environ": WORKER_ENVIRON}):
            yield
    finally:
        if saved is not None:
            os.environ["MALLOC_TRIM_THRESHOLD_"] = saved


class BackendError(RuntimeError):
    """The chosen way of running is not available (e.g. no scheduler at the given address)."""


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds")


# --- the run log ---------------------------------------------------------------------


class RunLog:
    """Append-only JSON lines; each line is one ``write`` on an O_APPEND descriptor, then fsync.

    One write per line keeps lines of concurrent runners whole on local file
    systems; a line cut by a crash is skipped by ``read_log``.
    """

    def __init__(self, folder: Path, runner: str):
        self.path = Path(folder) / RUN_LOG
        self.runner = runner

    def append(self, event: str, **fields) -> None:
        record = {"time": _now(), "event": event, "runner": self.runner, "host": HOST, "pid": os.getpid(), **fields}
        line = (json.dumps(record, default=str) + "\n").encode()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)


def read_log(folder) -> list[dict]:
    """The events of a folder's run log, oldest first (a partial last line is skipped)."""
    path = Path(folder) / RUN_LOG
    if not path.is_file():
        return []
    events = []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        with contextlib.suppress(json.JSONDecodeError):
            events.append(json.loads(line))
    return events


# --- claims --------------------------------------------------------------------------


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


class Claims:
    """Per-run claim files in ``<folder>/.claims`` (see the module docstring for the policy)."""

    def __init__(self, folder: Path, stale_after: float = STALE_AFTER, runner: str | None = None):
        self.dir = Path(folder) / CLAIMS
        self.dir.mkdir(parents=True, exist_ok=True)
        self.stale_after = stale_after
        self.token = secrets.token_hex(8)
        self.runner = runner or f"{HOST}:{os.getpid()}:{self.token}"
        self.held: set[str] = set()
        self._lock = threading.Lock()

    def path(self, rid: str) -> Path:
        return self.dir / f"{rid}.claim"

    def _create(self, rid: str) -> bool:
        try:
            fd = os.open(self.path(rid), os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        try:
            record = {"host": HOST, "pid": os.getpid(), "token": self.token, "runner": self.runner, "time": _now()}
            os.write(fd, json.dumps(record).encode())
            os.fsync(fd)
        finally:
            os.close(fd)
        with self._lock:
            self.held.add(rid)
        return True

    def holder(self, rid: str) -> dict | None:
        """The claim's record; {} while it is being written; None if there is no claim."""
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
        """Why the claim no longer protects a computation, or None if its holder may still be at work."""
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
        """``stale_reason`` for a readable claim; age alone for an empty or unreadable one."""
        if holder:
            return self.stale_reason(rid, holder)
        # empty or unreadable: its writer died between O_EXCL and write (which take microseconds)
        try:
            age = time.time() - self.path(rid).stat().st_mtime
        except FileNotFoundError:
            return "released"
        return f"unreadable claim older than {BREAK_STALE_AFTER:g} s" if age > BREAK_STALE_AFTER else None

    def _break(self, rid: str, holder: dict) -> bool:
        """Delete a stale claim, at most one runner at a time (through an O_EXCL '.break' file)."""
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

    def try_claim(self, rid: str) -> tuple[bool, str | None]:
        """(claimed, why a stale claim was taken over or None)."""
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
        """Remove a stale claim on ``rid`` (its holder died after writing the result); why, or None."""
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

    def is_claimed(self, rid: str) -> dict | None:
        """The live holder of a run's claim, or None (no claim, or a stale one)."""
        holder = self.holder(rid)
        if holder is None or self._why_stale(rid, holder):
            return None
        return holder or {"unreadable": True}  # being written: held all the same


class Heartbeat:
    """A daemon thread refreshing the held claims, so that a live runner's claims never look stale."""

    def __init__(self, claims: Claims, every: float):
        self.claims = claims
        self.every = every
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name="angio-sweep-heartbeat", daemon=True)

    def _beat(self):
        while not self._stop.wait(self.every):
            self.claims.heartbeat()

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=5)


# --- computing one run (in this process or in a dask worker) ----------------------------


def compute_run(config, attrs: dict, progress: Callable[[int, int], None] | None = None):
    """Simulate one configuration and return its dataset with the runner's provenance attributes."""
    from ..model.simulate import run  # deferred: py-pde is slow to import and planning needs none of it

    cpu0 = time.thread_time()
    ds = run(config, progress=progress)
    ds.attrs.update(attrs)
    # CPU seconds of the computing thread: with wall_time, tells a slow run from one that waited for a core
    ds.attrs["cpu_time"] = time.thread_time() - cpu0
    return ds


def share_numba_threads(threads: int | None) -> int:
    """Limit numba's threads in the calling thread to ``threads`` (None: leave them); returns the count.

    The semi-implicit CG runs on numba's threads on very large grids (1000 x
    1000): local workers each get cores // workers so as not to oversubscribe
    the cores. Set at run time (numba.set_num_threads), not through
    NUMBA_NUM_THREADS: a nanny copies its workers' environment into the
    client process, whose numba has already started its threads.
    """
    import numba

    if threads is not None:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    return numba.get_num_threads()


def _dask_compute(config, attrs: dict, every: float, numba_threads: int | None = None):
    """``compute_run`` in a dask worker, reporting progress to the client through worker events."""
    from distributed import get_worker

    share_numba_threads(numba_threads)
    worker = get_worker()
    rid = attrs["run_id"]
    last = [0.0]

    def progress(step: int, n: int) -> None:
        now = time.monotonic()
        if now - last[0] >= every:
            last[0] = now
            with contextlib.suppress(Exception):  # progress is a nicety: never let it fail a run
                worker.log_event(PROGRESS_TOPIC, {"run_id": rid, "step": step, "n": n})

    return compute_run(config, attrs, progress)


@dataclass(eq=False)  # hashed by identity: the serial backend's handle is the task itself
class Task:
    planned: PlannedRun
    attrs: dict
    started: float = 0.0


class SerialBackend:
    """Runs each task in this process when it is waited for."""

    description = "serially in this process"

    def __init__(self, on_progress: Callable[[str, int, int], None]):
        self.slots = 1
        self.depth = 1
        self.on_progress = on_progress
        self._queue: collections.deque = collections.deque()

    def submit(self, task: Task):
        self._queue.append(task)
        return task

    def wait(self, handles, timeout: float):
        task = self._queue.popleft()
        rid = task.planned.run_id
        try:
            return [(task, compute_run(task.planned.config, task.attrs,
                                       lambda step, n: self.on_progress(rid, step, n)), None)]
        except Exception as err:  # noqa: BLE001 - recorded as an error of this run; the sweep goes on
            return [(task, None, err)]

    def close(self):
        pass


class DaskBackend:
    """Tasks on a dask.distributed cluster: a LocalCluster of processes, or an existing scheduler."""

    def __init__(self, on_progress, *, workers: int | None = None, scheduler: str | None = None,
                 progress_every: float = 5.0):
        from distributed import Client, LocalCluster

        # set_as_default=False: as the default client, xarray would take a cluster-wide lock for every
        # attribute it writes to a run file (~1 ms each, 0.3 s per file); files are written here, locally
        self.cluster = None
        self.numba_threads = None  # on a cluster of its own, whoever starts the workers decides
        if scheduler:
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as err:
                raise BackendError(f"cannot reach the dask scheduler at {scheduler}: {err}") from None
            self.description = f"on the dask cluster at {scheduler}"
        else:
            n = workers or os.cpu_count() or 1
            with warnings.catch_warnings(), _worker_environ():
                warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                            dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster, set_as_default=False)
            self.numba_threads = max(1, (os.cpu_count() or 1) // n)
            self.description = f"on {n} local dask worker process{'es' if n != 1 else ''}"
        self.slots = max(1, sum(self.client.nthreads().values()))
        # one run more than there are workers: it waits at the scheduler, so that a worker starts its next
        # run at once instead of idling while the runner writes the last result (claimed all the same)
        self.depth = self.slots + 1
        self.progress_every = progress_every
        self.on_progress = on_progress
        with contextlib.suppress(Exception):
            self.client.subscribe_topic(PROGRESS_TOPIC, self._progress_event)
        self._done: queue.Queue = queue.Queue()

    def _progress_event(self, event):
        message = event[1] if isinstance(event, tuple) else event
        with contextlib.suppress(Exception):
            self.on_progress(message["run_id"], message["step"], message["n"])

    def submit(self, task: Task):
        future = self.client.submit(_dask_compute, task.planned.config, task.attrs, self.progress_every,
                                    self.numba_threads, key=f"angio-run-{task.planned.run_id}-{secrets.token_hex(4)}", pure=False)
        future.add_done_callback(self._done.put)  # not distributed.wait: it needs a default client
        return future

    def wait(self, handles, timeout: float):
        try:
            future = self._done.get(timeout=timeout)
        except queue.Empty:
            return []
        try:
            return [(future, future.result(), None)]
        except Exception as err:  # noqa: BLE001 - a worker died or the task raised: an error of this run
            return [(future, None, err)]

    def close(self):
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


# --- outcomes and progress --------------------------------------------------------------------


@dataclass(frozen=True)
class RunOutcome:
    """What happened to one run of the sweep."""

    run_id: str
    path: Path
    status: str  # completed, failed (the model failed: recorded in the file), error (nothing written)
    wall_time: float
    label: str = ""
    failure_reason: str = ""
    skipped: bool = False  # an existing result was kept
    by_other: bool = False  # another runner computed it meanwhile


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    if seconds < 10:
        return f"{seconds:.2g}s"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s" if m else f"{s}s"


class Progress:
    """Lines on a stream: one per finished run with done / failed / remaining and an ETA; per-run
    progress of long runs every ``every`` seconds."""

    def __init__(self, stream, total: int, every: float = 10.0, quiet: bool = False):
        self.stream = stream
        self.total = total
        self.every = every
        self.quiet = quiet
        self.done = self.failed = 0
        self.computed = 0
        self.t0 = time.monotonic()
        self.running: dict[str, tuple[str, float]] = {}
        self._last_progress: dict[str, float] = {}
        self._lock = threading.Lock()

    def print(self, text: str) -> None:
        if self.quiet:
            return
        with self._lock:
            print(text, file=self.stream, flush=True)

    def counted(self, outcome: RunOutcome) -> None:
        """A kept or finished run: counts only."""
        if outcome.status == "completed":
            self.done += 1
        else:
            self.failed += 1

    def eta(self, remaining: int, slots: int) -> float:
        if not self.computed:
            return math.nan
        elapsed = time.monotonic() - self.t0
        return elapsed / self.computed * remaining

    def started(self, rid: str, label: str) -> None:
        self.running[rid] = (label, time.monotonic())

    def finished(self, outcome: RunOutcome, slots: int) -> None:
        self.running.pop(outcome.run_id, None)
        self.counted(outcome)
        if not outcome.by_other:
            self.computed += 1
        remaining = self.total - self.done - self.failed
        n = self.done + self.failed
        width = len(str(self.total))
        line = (f"[{n:>{width}}/{self.total}] {outcome.status:<9} {outcome.wall_time:8.2f} s  {outcome.run_id}  "
                f"{outcome.label or '-'}  | done {self.done}, failed {self.failed}, remaining {remaining}, "
                f"ETA {_duration(self.eta(remaining, slots)) if remaining else '0s'}")
        if outcome.by_other:
            line += "  (computed by another runner)"
        if outcome.failure_reason:
            line += "  (" + " ".join(outcome.failure_reason.split()) + ")"
        self.print(line)

    def run_progress(self, rid: str, step: int, n: int) -> None:
        """A running run's step: printed if it has run for ``every`` s since its last line."""
        now = time.monotonic()
        label, since = self.running.get(rid, ("", now))
        if now - self._last_progress.get(rid, since) < self.every:
            return
        self._last_progress[rid] = now
        self.print(f"      running  {rid}  {label or '-'}  step {step}/{n} ({100 * step / max(n, 1):.0f}%), "
                   f"{_duration(now - since)} so far")


# --- the runner ----------------------------------------------------------------------------


@dataclass
class SweepOptions:
    """How to run: where to, on what, and what to do with existing results."""

    out_dir: Path | None = None
    mode: str = "auto"  # auto (local dask if more than one run to compute, else serial), serial, local, scheduler
    workers: int | None = None
    scheduler: str | None = None
    retry_failed: bool = False
    overwrite: bool = False
    stale_after: float = STALE_AFTER
    heartbeat: float | None = None
    poll: float = 0.5
    progress_every: float = 10.0
    stream: object = None
    quiet: bool = False


@dataclass
class SweepResult:
    folder: Path
    outcomes: list[RunOutcome] = field(default_factory=list)

    @property
    def failed(self) -> list[RunOutcome]:
        return [o for o in self.outcomes if o.status != "completed"]


def result_path(folder: Path, rid: str) -> Path:
    return Path(folder) / f"{rid}.nc"


def _kept(status: dict | None, planned: PlannedRun, options: SweepOptions) -> bool:
    """Whether an existing result stands (it is this configuration's, and not to be redone)."""
    if status is None or status.get("config_json") != planned.config.to_json() or options.overwrite:
        return False
    return status.get("status") == "completed" or (status.get("status") == "failed" and not options.retry_failed)


def _signature(path: Path) -> tuple | None:
    """Identity of a file's current version (a rename into place changes the inode)."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


def _outcome(planned: PlannedRun, folder: Path, status: dict, **extra) -> RunOutcome:
    return RunOutcome(run_id=planned.run_id, path=result_path(folder, planned.run_id),
                      status=str(status.get("status", "error")), wall_time=float(status.get("wall_time", math.nan)),
                      label=planned.label, failure_reason=str(status.get("failure_reason", "")), **extra)


def _backend(options: SweepOptions, n_todo: int, on_progress):
    mode = options.mode
    if mode == "auto":
        mode = "serial" if n_todo <= 1 or options.workers == 1 or (os.cpu_count() or 1) == 1 and not options.workers \
            else "local"
    if mode == "serial":
        return SerialBackend(on_progress)
    if mode == "scheduler":
        return DaskBackend(on_progress, scheduler=options.scheduler, progress_every=options.progress_every / 2)
    return DaskBackend(on_progress, workers=options.workers, progress_every=options.progress_every / 2)


class _Runner:
    """One invocation of a sweep: the loop of claims, submissions, writes and log events."""

    def __init__(self, experiment, options: SweepOptions):
        self.experiment = experiment
        self.options = options
        self.folder = experiment.output_dir(options.out_dir)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.claims = Claims(self.folder, options.stale_after)
        self.log = RunLog(self.folder, self.claims.runner)
        self.seen: dict[str, tuple | None] = {}
        self.result = SweepResult(self.folder)
        runs = experiment.sweep.runs
        self.progress = Progress(options.stream or sys.stdout, len(runs), options.progress_every, options.quiet)

    # -- the manifest and what is already there

    def write_manifest(self) -> None:
        path = self.folder / MANIFEST
        for tmp in self.folder.glob(f".{MANIFEST}.tmp-*"):  # a killed writer's (a live one takes milliseconds)
            with contextlib.suppress(FileNotFoundError):
                if time.time() - tmp.stat().st_mtime > BREAK_STALE_AFTER:
                    tmp.unlink()
        manifest = build_manifest(self.experiment)
        with contextlib.suppress(OSError, ValueError):
            old = json.loads(path.read_text())
            if [r["run_id"] for r in old.get("runs", [])] != [r["run_id"] for r in manifest["runs"]]:
                self.log.append("manifest-replaced", previous_experiment=old.get("experiment"),
                                previous_runs=len(old.get("runs", [])))
        write_json_atomic(path, manifest)

    def triage(self) -> list[PlannedRun]:
        """Count the results that stand; return the runs to compute."""
        todo = []
        for planned in self.experiment.sweep.runs:
            path = result_path(self.folder, planned.run_id)
            self.seen[planned.run_id] = _signature(path)
            status = read_status(path)
            if _kept(status, planned, self.options):
                if reason := self.claims.clear_stale(planned.run_id):  # killed between its rename and release
                    self.log.append("claim-cleared", run_id=planned.run_id, reason=reason)
                outcome = _outcome(planned, self.folder, status, skipped=True)
                self.result.outcomes.append(outcome)
                self.progress.counted(outcome)
            else:
                todo.append(planned)
        return todo

    def _done_meanwhile(self, planned: PlannedRun) -> RunOutcome | None:
        """A result that appeared since this sweep started (another runner's), or that stands anyway."""
        path = result_path(self.folder, planned.run_id)
        status = read_status(path)
        if status is None or status.get("config_json") != planned.config.to_json():
            return None
        fresh = _signature(path) != self.seen.get(planned.run_id)  # written since triage: by another runner
        if fresh or _kept(status, planned, self.options):
            return _outcome(planned, self.folder, status, by_other=True)
        return None

    # -- the loop

    def _claim(self, planned: PlannedRun) -> str:
        """'mine' (claimed; stray temporaries removed), 'busy' (another runner's) or 'done'."""
        got, stale = self.claims.try_claim(planned.run_id)
        if not got:
            return "busy"
        if stale:
            self.log.append("claim-taken-over", run_id=planned.run_id, reason=stale)
        if (outcome := self._done_meanwhile(planned)) is not None:
            self.claims.release(planned.run_id)
            self._record(outcome)
            return "done"
        for tmp in self.folder.glob(f".{planned.run_id}.nc.tmp-*"):
            tmp.unlink(missing_ok=True)  # a killed writer's: nobody else writes this run while we hold its claim
        return "mine"

    def _record(self, outcome: RunOutcome) -> None:
        self.result.outcomes.append(outcome)
        self.progress.finished(outcome, getattr(self, "slots", 1))

    def _finish(self, task: Task, ds, error) -> None:
        planned = task.planned
        rid = planned.run_id
        try:
            if error is not None:
                reason = f"{type(error).__name__}: {error}"
                self.log.append("error", run_id=rid, coords=planned.coords, reason=reason)
                outcome = RunOutcome(rid, result_path(self.folder, rid), "error", time.time() - task.started,
                                     planned.label, reason)
            else:
                write_run(ds, result_path(self.folder, rid))
                attrs = ds.attrs
                event = "finish" if attrs.get("status") == "completed" else "fail"
                self.log.append(event, run_id=rid, coords=planned.coords, status=attrs.get("status"),
                                wall_time=attrs.get("wall_time"), failure_reason=attrs.get("failure_reason", ""),
                                failure_step=attrs.get("failure_step", -1))
                outcome = _outcome(planned, self.folder, attrs)
        finally:
            self.claims.release(rid)
        self._record(outcome)

    def _submit(self, backend, planned: PlannedRun, in_flight: dict) -> None:
        attrs = sweep_attrs(self.experiment, planned)
        task = Task(planned, attrs, time.time())
        self.log.append("start", run_id=planned.run_id, coords=planned.coords)
        self.progress.started(planned.run_id, planned.label)
        in_flight[backend.submit(task)] = task

    def _revisit(self, deferred: list[PlannedRun]) -> list[PlannedRun]:
        """Runs other runners held: finished by them now, or claimable (released without a result, or stale)."""
        still, ready = [], []
        for planned in deferred:
            if (outcome := self._done_meanwhile(planned)) is not None:
                self._record(outcome)
            elif self.claims.is_claimed(planned.run_id):
                still.append(planned)
            else:
                ready.append(planned)
        deferred[:] = still
        return ready

    def loop(self, backend, todo: list[PlannedRun]) -> None:
        pending = collections.deque(todo)
        deferred: list[PlannedRun] = []
        in_flight: dict = {}
        self.slots = backend.slots
        self.progress.t0 = time.monotonic()  # the ETA counts computing, not starting a cluster
        while pending or in_flight or deferred:
            while pending and len(in_flight) < backend.depth:
                planned = pending.popleft()
                state = self._claim(planned)
                if state == "mine":
                    self._submit(backend, planned, in_flight)
                elif state == "busy":
                    deferred.append(planned)
            if in_flight:
                for handle, ds, error in backend.wait(in_flight, timeout=self.options.poll):
                    self._finish(in_flight.pop(handle), ds, error)
            elif deferred:
                time.sleep(self.options.poll)
            if deferred and (not pending or not in_flight):
                pending.extend(self._revisit(deferred))

    def run(self) -> SweepResult:
        self.write_manifest()
        todo = self.triage()
        sweep = self.experiment.sweep
        kept = len(self.result.outcomes)
        shape = " x ".join(f"{a.name} {len(a.labels)}" for a in sweep.axes) or "a single run"
        self.log.append("sweep-start", experiment=self.experiment.name, runs=len(sweep.runs), kept=kept,
                        todo=len(todo))
        backend = _backend(self.options, len(todo), self.progress.run_progress) if todo else None
        where = backend.description if backend else ""
        if backend is not None:
            self.log.append("backend-ready", backend=where, slots=backend.slots)
        self.progress.print(f"sweep {self.experiment.name}: {len(sweep.runs)} run{'s' * (len(sweep.runs) != 1)} "
                            f"({shape}) -> {self.folder}/; {kept} already there"
                            + (f" ({self.progress.failed} failed, kept)" if self.progress.failed else "")
                            + (f"; {len(todo)} to run {where}" if todo else "; nothing to run"))
        heartbeat = self.options.heartbeat or max(1.0, min(30.0, self.options.stale_after / 4))
        try:
            if backend is not None:
                with Heartbeat(self.claims, heartbeat):
                    self.loop(backend, todo)
        except BaseException as err:
            self.log.append("sweep-interrupted", reason=f"{type(err).__name__}: {err}")
            raise
        finally:
            self.claims.release_all()
            if backend is not None:
                backend.close()
        counts = collections.Counter(o.status for o in self.result.outcomes)
        self.log.append("sweep-end", **{k: counts.get(k, 0) for k in ("completed", "failed", "error")})
        return self.result


def run_sweep(experiment, options: SweepOptions | None = None) -> SweepResult:
    """Run (or resume) every run of ``experiment`` into its results folder; see the module docstring."""
    return _Runner(experiment, options or SweepOptions()).run()


# --- what a folder holds -------------------------------------------------------------------


def sweep_states(folder, runs, stale_after: float = STALE_AFTER) -> dict[str, dict]:
    """Per run id: {"state": completed | failed | running | missing, ...status attributes, "holder"}."""
    folder = Path(folder)
    claims_dir = folder / CLAIMS
    claims = Claims(folder, stale_after) if claims_dir.is_dir() else None
    out = {}
    for run in runs:
        rid = run["run_id"] if isinstance(run, dict) else run.run_id
        status = read_status(result_path(folder, rid)) or {}
        state = status.get("status") if status.get("status") in ("completed", "failed") else "missing"
        holder = claims.is_claimed(rid) if claims is not None else None
        if state == "missing" and holder is not None:
            state = "running"
        out[rid] = {**status, "state": state, "holder": holder}
    return out


# --- what a sweep will cost ------------------------------------------------------------------

PROBE_STEPS = 100


def _cost_class(config) -> tuple:
    """Runs of a class cost about the same per step: same stepper, grid and number of cells."""
    return (config.stepper.name, tuple(config.grid.shape), config.cells.count)


def _class_text(key: tuple) -> str:
    name, shape, cells = key
    return f"{name}, {' x '.join(map(str, shape))} grid, {cells} cells"


def _per_step_from_results(folder: Path) -> dict[tuple, list[float]]:
    """Seconds per step of earlier completed runs in ``folder``, by cost class."""
    from ..config.schema import RunConfig

    out: dict[tuple, list[float]] = {}
    for path in Path(folder).glob("*.nc"):
        status = read_status(path)
        if not status or status.get("status") != "completed" or not status.get("steps_taken"):
            continue
        try:
            config = RunConfig.model_validate_json(status["config_json"])
        except Exception:  # noqa: BLE001 - a file of another version: no estimate from it
            continue
        out.setdefault(_cost_class(config), []).append(float(status["wall_time"]) / int(status["steps_taken"]))
    return out


def probe_seconds_per_step(config, steps: int = PROBE_STEPS) -> float:
    """Seconds per step of ``config`` from a short run of ``steps`` steps (compilation excluded).

    Early steps cost about what later ones do: the work per step follows the
    number of grid points near cells, which moves but does not grow much.
    """
    from ..model.simulate import run

    t_probe = steps * config.time.dt
    short = config.model_copy(update={
        "time": config.time.model_copy(update={"t_end": t_probe}),
        "output": config.output.model_copy(update={"field_interval": t_probe, "cell_interval": t_probe}),
    })
    ds = run(short)
    timed = ds.attrs.get("solver_time", math.nan) + ds.attrs.get("tracker_time", math.nan)
    seconds = timed if math.isfinite(timed) and timed > 0 else ds.attrs["wall_time"]
    return seconds / max(int(ds.attrs["steps_taken"]), 1)


@dataclass
class Estimate:
    """Expected compute time of the runs still to do, by cost class, and where each figure came from."""

    rows: list[tuple[str, int, float, str]] = field(default_factory=list)  # class, runs, s per run, source

    @property
    def seconds(self) -> float:
        return sum(n * s for _, n, s, _ in self.rows)

    def lines(self) -> list[str]:
        if not self.rows:
            return ["  cost: nothing to run"]
        out = [f"  cost: about {_duration(self.seconds)} of compute for {sum(n for _, n, _, _ in self.rows)} "
               f"runs (divide by the number of workers)"]
        for text, n, s, source in self.rows:
            out.append(f"    {n:>5} x {_duration(s):>7}  {text}  ({source})")
        return out


def estimate_sweep(folder, runs, todo, probe: bool = True) -> Estimate:
    """Cost of ``todo``: from earlier results in ``folder``, else (``probe``) a short timing run per class."""
    earlier = _per_step_from_results(folder) if Path(folder).is_dir() else {}
    classes: dict[tuple, list] = {}
    for planned in todo:
        classes.setdefault(_cost_class(planned.config), []).append(planned)
    estimate = Estimate()
    for key, members in classes.items():
        steps = sum(p.config.time.steps for p in members) / len(members)
        if key in earlier:
            per_step = sorted(earlier[key])[len(earlier[key]) // 2]
            source = f"median of {len(earlier[key])} earlier runs"
        elif probe:
            per_step = probe_seconds_per_step(members[0].config)
            source = f"timing run of {PROBE_STEPS} steps"
        else:
            estimate.rows.append((_class_text(key), len(members), math.nan, "no earlier runs; timing skipped"))
            continue
        estimate.rows.append((_class_text(key), len(members), per_step * steps, source))
    return estimate
