"""Where runs compute: serially in this process, on a local dask cluster, or on a remote scheduler.

Locally (dask) the runner starts a LocalCluster of worker processes with one
thread each; given ``--scheduler ADDRESS`` it submits to that cluster instead
and changes nothing else. Workers there need ``angio_sweep`` importable (the
same version: run ids hash it) and, for speed,
``distributed.nanny.pre-spawn-environ`` without ``MALLOC_TRIM_THRESHOLD_``
(see ``WORKER_ENVIRON``). A worker that dies takes its run with it: the run is
reported as an error, nothing is written, and the next invocation runs it
again. Workers compute and return the dataset (``compute``); only the runner writes files.
A lost scheduler (the client closed, or not reconnected within
SCHEDULER_LOST_AFTER) stops the sweep with ``SchedulerLost``: the runs in
flight are left to do, not recorded as errors, and the runner says how many.
"""

from __future__ import annotations

import collections
import contextlib
import importlib.util
import logging
import math
import os
import queue
import secrets
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass

from .compute import PROGRESS_TOPIC, _dask_compute, compute_run, share_numba_threads
from .plan import PlannedRun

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
    # deferred, start-up: loads dask (importing this module alone does not)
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


class SchedulerLost(BackendError):
    """The dask scheduler went away mid-sweep: no run of this sweep can finish there (the runner stops)."""


@dataclass(eq=False)  # hashed by identity: the serial backend's handle is the task itself
class Task:
    planned: PlannedRun
    attrs: dict
    started: float = 0.0
    trackers: tuple = ()  # py-pde trackers of the run (``pypde_trackers.TrackerSpec``: data, sent to workers)


class SerialBackend:
    """Runs each task in this process when it is waited for."""

    description = "serially in this process"

    def __init__(self, on_progress: Callable[[str, int, int], None], threads: int | None = None):
        self.slots = 1
        self.depth = 1
        self.on_progress = on_progress
        self.threads = threads  # numba's threads for each run (None: numba's default, all cores)
        self._queue: collections.deque = collections.deque()

    def submit(self, task: Task):
        self._queue.append(task)
        return task

    def wait(self, handles, timeout: float):
        task = self._queue.popleft()
        rid = task.planned.run_id
        share_numba_threads(self.threads)
        try:
            return [
                (
                    task,
                    compute_run(
                        task.planned.config,
                        task.attrs,
                        lambda *report: self.on_progress(rid, *report),
                        task.planned.budget,
                        task.trackers,
                    ),
                    None,
                )
            ]
        except Exception as err:  # noqa: BLE001 - recorded as an error of this run; the sweep goes on
            return [(task, None, err)]

    def close(self):
        pass


LOST_WORKER_AFTER = 60.0  # seconds without a worker before the runner says so (it keeps waiting for one)
# seconds the client may stay disconnected (it reconnects by itself within its connect timeout, then closes)
# before the sweep stops: a scheduler does not come back with the runs it had, so waiting longer gains nothing
SCHEDULER_LOST_AFTER = 60.0
CONNECTION_LOST = "scheduler-connection-lost"  # distributed's reason for the futures a lost connection cancels
DASHBOARD_ADDRESS = "127.0.0.1:0"  # a free port on loopback only: never reachable from another machine


def _dashboard_available() -> bool:

    return importlib.util.find_spec("bokeh") is not None


class DaskBackend:
    """Tasks on a dask.distributed cluster: a LocalCluster of processes, or an existing scheduler.

    A local cluster serves its dashboard on a free port of 127.0.0.1 (``dashboard``;
    it needs bokeh), whose address ``dashboard_link`` holds. With no worker for
    ``lost_after`` seconds while runs are in flight, ``on_warning`` is told which
    (once; again when a worker is back), and the runner keeps waiting: a worker that
    returns (a restarted nanny, a new worker of the scheduler) takes the runs up.
    """

    def __init__(
        self,
        on_progress,
        *,
        workers: int | None = None,
        scheduler: str | None = None,
        progress_every: float = 5.0,
        dashboard: bool = True,
        on_warning=None,
        lost_after: float = LOST_WORKER_AFTER,
        threads: int | None = None,
    ):
        # deferred, start-up: loads dask and distributed (importing this module alone does not)
        from distributed import Client, LocalCluster

        # set_as_default=False: as the default client, xarray would take a cluster-wide lock for every
        # attribute it writes to a run file (~1 ms each, 0.3 s per file); files are written here, locally
        self.cluster = None
        self.numba_threads = threads  # None on a cluster of its own: whoever starts the workers decides
        self.dashboard_link = ""
        self.dashboard_note = ""
        if scheduler:
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as err:
                raise BackendError(f"cannot reach the dask scheduler at {scheduler}: {err}") from None
            self.description = f"on the dask cluster at {scheduler}"
            if dashboard:
                with contextlib.suppress(Exception):
                    self.dashboard_link = self.client.dashboard_link or ""
        else:
            n = workers or os.cpu_count() or 1
            address = None
            if dashboard and _dashboard_available():
                address = DASHBOARD_ADDRESS
            elif dashboard:
                self.dashboard_note = "no dask dashboard: it needs bokeh >= 3.1 (pip install bokeh)"
            with warnings.catch_warnings(), _worker_environ():
                warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
                self.cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=address,
                    silence_logs=logging.ERROR,
                )
            self.client = Client(self.cluster, set_as_default=False)
            if address is not None:
                with contextlib.suppress(Exception):
                    self.dashboard_link = self.cluster.dashboard_link or ""
            self.numba_threads = threads or max(1, (os.cpu_count() or 1) // n)
            self.description = f"on {n} local dask worker process{'es' if n != 1 else ''}"
        self.slots = max(1, sum(self.client.nthreads().values()))
        # one run more than there are workers: it waits at the scheduler, so that a worker starts its next
        # run at once instead of idling while the runner writes the last result (claimed all the same)
        self.depth = self.slots + 1
        self.progress_every = progress_every
        self.on_progress = on_progress
        self.on_warning = on_warning or (lambda text: None)
        self.lost_after = lost_after
        self.scheduler_lost_after = SCHEDULER_LOST_AFTER
        self.scheduler_name = f"at {scheduler}" if scheduler else "of the local dask cluster"
        self._disconnected_since: float | None = None
        self._no_worker_since: float | None = None
        self._warned = False
        with contextlib.suppress(Exception):
            self.client.subscribe_topic(PROGRESS_TOPIC, self._progress_event)
        self._done: queue.Queue = queue.Queue()

    def _progress_event(self, event):
        message = event[1] if isinstance(event, tuple) else event
        with contextlib.suppress(Exception):
            self.on_progress(
                message["run_id"],
                message["step"],
                message["n"],
                message.get("seconds"),
                message.get("compiling", False),
            )

    def check_scheduler(self, now: float | None = None, cause: str = "") -> None:
        """Raise SchedulerLost once the client is closed, or disconnected for ``scheduler_lost_after`` s."""
        now = time.monotonic() if now is None else now
        status = str(getattr(self.client, "status", "running"))
        if status == "running" and not cause:
            self._disconnected_since = None
            return
        if self._disconnected_since is None:
            self._disconnected_since = now
        waited = now - self._disconnected_since
        if cause or status in ("closing", "closed", "failed") or waited >= self.scheduler_lost_after:
            raise SchedulerLost(
                f"lost the dask scheduler {self.scheduler_name} (client {status}"
                + (f" for {waited:.0f} s" if waited >= 1 else "")
                + (f"; {cause}" if cause else "")
                + ")"
            )

    def submit(self, task: Task):
        self.check_scheduler()
        planned = task.planned
        future = self.client.submit(
            _dask_compute,
            planned.config,
            task.attrs,
            self.progress_every,
            self.numba_threads,
            planned.budget,
            task.trackers,
            key=f"angio-run-{planned.run_id}-{secrets.token_hex(4)}",
            pure=False,
        )
        future.add_done_callback(self._done.put)  # not distributed.wait: it needs a default client
        return future

    def n_workers(self) -> int:
        try:
            return len(self.client.nthreads())
        except Exception:  # noqa: BLE001 - a scheduler that does not answer has no worker for us
            return 0

    def watch_workers(self, handles, now: float | None = None) -> None:
        """Warn (``on_warning``) once no worker has been there for ``lost_after`` s while runs wait; once back, say so."""
        now = time.monotonic() if now is None else now
        if self.n_workers():
            if self._warned:
                self.on_warning(f"a dask worker is back ({self.n_workers()} now): the sweep goes on")
            self._no_worker_since, self._warned = None, False
            return
        if self._no_worker_since is None:
            self._no_worker_since = now
        if not self._warned and now - self._no_worker_since >= self.lost_after:
            self._warned = True
            tasks = handles.values() if isinstance(handles, dict) else handles
            names = ", ".join(f"{t.planned.run_id} ({t.planned.label or '-'})" for t in tasks) or "none"
            self.on_warning(
                f"warning: no dask worker for {now - self._no_worker_since:.0f} s (lost, or none "
                f"started); waiting for one to return. Runs in flight: {names}"
            )

    def wait(self, handles, timeout: float):
        try:
            future = self._done.get(timeout=timeout)
        except queue.Empty:
            self.check_scheduler()  # before the workers: a lost scheduler has none, and never gets one back
            self.watch_workers(handles)
            return []
        try:
            return [(future, future.result(), None)]
        except Exception as err:  # noqa: BLE001 - a worker died or the task raised: an error of this run
            if CONNECTION_LOST in str(getattr(err, "reason", "")) or CONNECTION_LOST in str(err):
                # not this run's fault: it is left to do, like every run after it
                self.check_scheduler(cause="the runs in flight were cancelled")
            return [(future, None, err)]

    def close(self):
        # a client closed while it reconnects to a lost scheduler logs its cancelled reconnect as a traceback:
        # SchedulerLost has said what happened, in one line
        quiet = self._disconnected_since is not None
        client_log = logging.getLogger("distributed.client")
        level = client_log.level
        if quiet:
            client_log.setLevel(logging.CRITICAL)
        try:
            with contextlib.suppress(Exception):
                self.client.close()
        finally:
            client_log.setLevel(level)
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


# Start-up of a LocalCluster of 2 worker processes on this 2-core machine (shared, loaded), measured with
# the DaskBackend: 13-17 s to start, 3 s to close. Below this much compute, serial is sooner.
CLUSTER_STARTUP = 15.0


def auto_mode(
    n_todo: int, workers: int | None = None, estimated_seconds: float | None = None, startup: float = CLUSTER_STARTUP
) -> tuple[str, str]:
    """(mode, reason) for mode auto: serial unless local dask ends sooner.

    With ``n`` workers a sweep of total compute ``T`` takes about ``T`` serially
    and ``startup + T / n`` on dask, so dask pays off when ``T > startup * n / (n - 1)``.
    Without an estimate (nan / None) more than one run goes to dask, as before.
    """
    n = workers or os.cpu_count() or 1
    if n_todo <= 1:
        return "serial", "one run to compute"
    if n == 1:
        return "serial", "one core"
    n = min(n, n_todo)
    if estimated_seconds is None or not math.isfinite(estimated_seconds):
        return "local", "no cost estimate"
    threshold = startup * n / (n - 1)
    if estimated_seconds < threshold:
        return "serial", (
            f"about {estimated_seconds:.3g} s of compute: less than a local dask cluster's start-up "
            f"pays back ({threshold:.3g} s)"
        )
    return "local", f"about {estimated_seconds:.3g} s of compute over {n} workers"


def choose_backend(
    mode: str,
    n_todo: int,
    on_progress,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress_every: float = 10.0,
    dashboard: bool = True,
    on_warning=None,
    estimated_seconds: float | None = None,
    lost_after: float = LOST_WORKER_AFTER,
    threads: int | None = None,
):
    """The backend for ``mode`` (auto: see ``auto_mode``); ``threads``: numba's threads for each run."""
    if mode == "auto":
        mode, _ = auto_mode(n_todo, workers, estimated_seconds)
    if mode == "serial":
        return SerialBackend(on_progress, threads)
    common = dict(
        progress_every=progress_every,
        dashboard=dashboard,
        on_warning=on_warning,
        lost_after=lost_after,
        threads=threads,
    )
    if mode == "scheduler":
        return DaskBackend(on_progress, scheduler=scheduler, **common)
    return DaskBackend(on_progress, workers=workers, **common)
