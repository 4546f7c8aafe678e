"""The sweep loop: run (or resume) every run of an experiment into its results folder.

A results folder holds::

    <run id>.nc     one file per run, written atomically (runfile.write_run): complete or absent
    sweep.json      the manifest: design, labels and the run id at every point (folder.build_manifest)
    runlog.jsonl    one JSON line per event (runlog)
    index.jsonl     one JSON line per run file: its status and signature (index), a cache of what the files say
    .locks/         <run id>.lock while a runner computes that run (locks)
    analysis/       derived tables (metrics, study tables): beside the runs, never among them
    figures/        derived figures

Resume. A run whose file exists with status "completed" is never recomputed; a
"failed" one is kept (it is a result: the model blew up, with its reason and
step) unless ``retry_failed``; ``overwrite`` recomputes everything. Run ids hash
the fully resolved configuration and the package version, so a changed file
gives new ids and old results are neither reused nor mixed in (they stay in the
folder, outside the manifest). Because files appear only by an atomic rename
and are named by their configuration, a sweep killed at any moment (kill -9 of
every process) and run again ends with the same files as an uninterrupted one;
stray temporary files of the killed writer are removed when the run is next locked.

Integrity. Every existing result is read back once (``runfile.check_run``: each
variable's Fletcher-32 checksum) unless the run index has it, from the same
file (inode, mtime, size), as written or read back whole before; a corrupt or
truncated file is logged ("corrupt") and computed again (the new file replaces
it atomically). A
result without a finish line in the run log (a runner killed between its rename
and its log write) gets a "reconciled" line. Nothing is created (folder,
manifest, log, locks) before the backend is ready, so an unreachable scheduler
leaves no trace; a sweep with nothing to compute writes nothing but what the
folder lacks (a changed manifest, reconciled lines), so a complete read-only
folder can be "run". A failed write (full disk, lost permission) stops the sweep
with ``atomic.ResultsWriteError`` naming the folder: the results written before
stay, no partial file is left.

The folder must be shared by every runner (that is what makes two runners, or
a runner on each of two machines, safe: ``locks``); dask workers need not see
it: they compute and return the dataset, and only the runner writes files
(``backends``).

Over 400 lines: this docstring is the results-folder contract, and the loop's
steps (lock, submit, finish, revisit; choosing the backend they run on; opening
the folder) share one runner's state. What needs none of it has a module of its
own: ``options``, ``triage``, ``backends``, ``compute``, ``status``.
"""

from __future__ import annotations

import collections
import contextlib
import errno
import math
import os
import secrets
import sys
import time
from pathlib import Path

from . import estimate as estimates  # a module: the estimate is looked up when used (tests replace it)
from .atomic import ResultsWriteError, write_json_atomic
from .backends import SchedulerLost, Task, auto_mode, choose_backend
from .folder import ANALYSIS_DIR, MANIFEST, MANIFEST_FORMAT, build_manifest
from .index import INDEX, RunIndex
from .integrity import remove_stale_temporaries
from .locks import BREAK_STALE_AFTER, Heartbeat, RunLocks
from .manifest_check import parse_manifest
from .options import RunOutcome, SweepOptions, SweepResult
from .plan import PlannedRun
from .progress import Progress, SweepInterrupted, interrupted_text
from .provenance import sweep_attrs
from .runfile import run_path, write_run
from .runlog import HOST, RunLog, utc_now
from .triage import done_meanwhile, triage
from .triage import outcome as outcome_of

AUTO_PROBE_BUDGET = 60.0  # mode auto: seconds of timing runs at most (classes beyond it have no estimate)
WAITING_NOTE_EVERY = 60.0  # seconds between "waiting for ..." lines of a runner with nothing else to do


class _Runner:
    """One invocation of a sweep: the loop of locks, submissions, writes and log events."""

    def __init__(self, experiment, options: SweepOptions):
        self.experiment = experiment
        self.options = options
        self.folder = experiment.output_dir(options.out_dir)  # created only once there is something to write
        self._locks: RunLocks | None = None
        self.log = RunLog(self.folder, self.runner_id())
        self.notes: list[tuple[str, dict]] = []  # log events of triage, written once the backend is ready
        self.seen: dict[str, tuple | None] = {}
        self.strays: dict[str, list[Path]] = {}  # run id -> temporaries of killed writers found at triage
        self._index: RunIndex | None = None
        self.result = SweepResult(self.folder)
        runs = experiment.sweep.unique_runs
        self.progress = Progress(
            options.stream or sys.stdout,
            len(runs),
            options.progress_every,
            options.quiet,
            live=options.live,
            name=experiment.name,
        )

    @staticmethod
    def runner_id() -> str:
        """This runner in the log and on its locks: host, pid and a random token."""
        return f"{HOST}:{os.getpid()}:{secrets.token_hex(8)}"

    @property
    def locks(self) -> RunLocks:
        """The folder's run locks; ``.locks/`` is created on first use (a sweep with nothing to do never does)."""
        if self._locks is None:
            self._locks = RunLocks(self.folder, self.options.stale_after, runner=self.log.runner)
        return self._locks

    @property
    def index(self) -> RunIndex:
        """The folder's run index, read on first use (``index``)."""
        if self._index is None:
            self._index = RunIndex(self.folder)
        return self._index

    def _writing(self, what: str, write, *args, **kwargs):
        """``write(*args, **kwargs)``, an OSError of which (full disk, no permission) is a ResultsWriteError."""
        try:
            return write(*args, **kwargs)
        except ResultsWriteError:
            raise
        except OSError as err:
            raise ResultsWriteError(self.folder, what, err) from err

    # -- the manifest and what is already there

    def write_manifest(self) -> None:
        """Write sweep.json, unless it holds this manifest already (a read-only complete folder stays untouched)."""
        path = self.folder / MANIFEST
        for tmp in self.folder.glob(f".{MANIFEST}.tmp-*"):  # a killed writer's (a live one takes milliseconds)
            with contextlib.suppress(OSError):  # gone meanwhile, or a read-only folder
                if time.time() - tmp.stat().st_mtime > BREAK_STALE_AFTER:
                    tmp.unlink()
        remove_stale_temporaries(
            self.folder, self.folder / ANALYSIS_DIR
        )  # killed writers' (explore.nc, tables...): never a live writer's
        manifest = build_manifest(self.experiment)
        old = None
        with contextlib.suppress(OSError, ValueError):  # none, or damaged: this run writes it again
            old = parse_manifest(path.read_bytes(), path, MANIFEST_FORMAT)
        if old == manifest:
            return
        if old is not None and [r["run_id"] for r in old.get("runs", [])] != [r["run_id"] for r in manifest["runs"]]:
            self._writing(
                "runlog.jsonl",
                self.log.append,
                "manifest-replaced",
                previous_experiment=old.get("experiment"),
                previous_runs=len(old.get("runs", [])),
            )
        self._writing(MANIFEST, write_json_atomic, path, manifest)

    def triage(self) -> list[PlannedRun]:
        """Count the results that stand (``triage``); return the runs to compute. Writes nothing."""
        found = triage(
            self.folder, self.experiment.sweep.unique_runs, self.options, self.index, lambda: self.locks, self.progress
        )
        self.result.outcomes.extend(found.kept)
        self.notes.extend(found.notes)
        self.seen, self.strays = found.seen, found.strays
        return found.todo

    def _done_meanwhile(self, planned: PlannedRun) -> RunOutcome | None:
        return done_meanwhile(self.folder, planned, self.seen)

    # -- the loop

    def _lock(self, planned: PlannedRun) -> str:
        """'mine' (locked; stray temporaries removed), 'busy' (another runner's) or 'done'."""
        got, stale = self.locks.try_lock(planned.run_id)
        if not got:
            return "busy"
        if stale:
            self._writing("runlog.jsonl", self.log.append, "lock-taken-over", run_id=planned.run_id, reason=stale)
        if (outcome := self._done_meanwhile(planned)) is not None:
            self.locks.release(planned.run_id)
            self._record(outcome)
            return "done"
        # a killed writer's: nobody else writes this run while we hold its lock. Those of writers killed before
        # this sweep were listed at triage (one listing of the folder, not one per run); one killed since held
        # the run's lock, which was stale when we took it
        strays = self.strays.pop(planned.run_id, [])
        if stale:
            strays = self.folder.glob(f".{run_path(self.folder, planned.run_id).name}.tmp-*")
        for tmp in strays:
            tmp.unlink(missing_ok=True)
        return "mine"

    def _record(self, outcome: RunOutcome) -> None:
        self.result.outcomes.append(outcome)
        self.progress.finished(outcome, getattr(self, "slots", 1))

    def _finish(self, task: Task, ds, error) -> PlannedRun | None:
        """Write a computed run, or record its error; always release its lock.

        A runner writes a run's file only while it holds the run's lock: if the
        lock was taken over meanwhile (this runner looked dead: suspended, a
        stalled disk), the new holder's result stands, and a run it has not
        written yet is returned to be revisited.
        """
        planned = task.planned
        rid = planned.run_id
        try:
            if error is None and (holder := self.locks.holder(rid) or {}).get("token") != self.locks.token:
                self._writing("runlog.jsonl", self.log.append, "lock-lost", run_id=rid, holder=holder.get("runner", ""))
                if (outcome := self._done_meanwhile(planned)) is None:
                    return planned
            elif error is not None:
                reason = f"{type(error).__name__}: {error}"
                self.log.append("error", run_id=rid, coords=planned.coords, reason=reason)
                outcome = RunOutcome(
                    rid, run_path(self.folder, rid), "error", time.time() - task.started, planned.label, reason
                )
            else:
                path = run_path(self.folder, rid)
                self._writing(path.name, write_run, ds, path)  # a full disk: no partial file, the sweep stops
                self.index.record(rid, ds)  # after the rename: a kill -9 in between leaves a file to re-index
                self._writing(INDEX, self.index.flush)
                attrs = ds.attrs
                event = "finish" if attrs.get("status") == "completed" else "fail"
                self._writing(
                    "runlog.jsonl",
                    self.log.append,
                    event,
                    run_id=rid,
                    coords=planned.coords,
                    status=attrs.get("status"),
                    wall_time=attrs.get("wall_time"),
                    failure_reason=attrs.get("failure_reason", ""),
                    failure_step=attrs.get("failure_step", -1),
                )
                outcome = outcome_of(planned, self.folder, attrs)
        finally:
            self.locks.release(rid)
        self._record(outcome)
        return None

    def _submit(self, backend, planned: PlannedRun, in_flight: dict) -> None:
        attrs = sweep_attrs(self.experiment, planned)
        task = Task(planned, attrs, time.time(), getattr(self.experiment, "trackers", ()))
        # not fsynced: a start line lost in a host crash is a run not started, which resume computes anyway
        self._writing(
            "runlog.jsonl", self.log.append, "start", durable=False, run_id=planned.run_id, coords=planned.coords
        )
        self.progress.started(planned.run_id, planned.label, planned.config.time.steps, planned.config.time.dt)
        in_flight[backend.submit(task)] = task

    def _revisit(self, deferred: list[PlannedRun]) -> list[PlannedRun]:
        """Runs other runners held: finished by them now, or lockable (released without a result, or stale)."""
        still, ready = [], []
        for planned in deferred:
            if (outcome := self._done_meanwhile(planned)) is not None:
                self._record(outcome)
            elif self.locks.is_locked(planned.run_id):
                still.append(planned)
            else:
                ready.append(planned)
        deferred[:] = still
        return ready

    def _say_waiting(self, deferred: list[PlannedRun], shown: int = 3) -> None:
        """With nothing of its own to compute: which locks the runner waits for (at once, then every minute)."""
        now = time.monotonic()
        if now - getattr(self, "_said_waiting", -math.inf) < WAITING_NOTE_EVERY:
            return
        self._said_waiting = now
        held = "; ".join(self.locks.waiting_for(p.run_id) for p in deferred[:shown])
        self.progress.print(
            f"waiting for {len(deferred)} run{'s' * (len(deferred) != 1)} that other runners "
            f"hold: {held}" + (f"; and {len(deferred) - shown} more" if len(deferred) > shown else "")
        )

    def loop(self, backend, todo: list[PlannedRun]) -> None:
        pending = collections.deque(todo)
        deferred: list[PlannedRun] = []
        in_flight: dict = {}
        self.in_flight = in_flight  # what Ctrl-C stops (``run``)
        self.slots = backend.slots
        self.progress.slots = backend.slots
        estimated = getattr(self, "run_costs", {})  # each run's estimated seconds (mode auto), else steps x points
        costs = {p.run_id: estimated.get(p.run_id, math.nan) for p in todo}
        if not all(math.isfinite(c) and c > 0 for c in costs.values()):
            costs = {p.run_id: _relative_cost(p) for p in todo}
        self.progress.expect(costs)
        try:
            self._loop(backend, pending, deferred, in_flight)
        except SchedulerLost as err:  # no run of this sweep can finish there: stop, saying what is left
            left = len(self.experiment.sweep.unique_runs) - len(self.result.outcomes)
            raise SchedulerLost(
                f"{err}: {left} run{'s' * (left != 1)} of this sweep left to do (nothing written "
                f"for them; 'angio-sweep run' again computes them)"
            ) from None

    def _loop(self, backend, pending: collections.deque, deferred: list, in_flight: dict) -> None:
        while pending or in_flight or deferred:
            while pending and len(in_flight) < backend.depth:
                planned = pending.popleft()
                state = self._lock(planned)
                if state == "mine":
                    self._submit(backend, planned, in_flight)
                elif state == "busy":
                    deferred.append(planned)
            if in_flight:
                for handle, ds, error in backend.wait(in_flight, timeout=self.options.poll):
                    if (lost := self._finish(in_flight.pop(handle), ds, error)) is not None:
                        deferred.append(lost)
            elif deferred:
                self._say_waiting(deferred)
                time.sleep(self.options.poll)
            if deferred and (not pending or not in_flight):
                pending.extend(self._revisit(deferred))

    def _backend(self, todo: list[PlannedRun]):
        """The backend to compute ``todo`` on; in mode auto serial or local dask by the estimated cost."""

        o = self.options
        mode, reason = o.mode, ""
        if mode == "auto":
            seconds = None
            if o.estimate and len(todo) > 1 and (o.workers or 2) > 1:
                self.progress.print(
                    f"{self.experiment.name}: estimating the cost of {len(todo)} runs "
                    "(earlier results, else short timing runs) to choose serial or dask ..."
                )
                try:
                    estimate = estimates.estimate_sweep(
                        self.folder, self.experiment.sweep.unique_runs, todo, probe_budget=AUTO_PROBE_BUDGET
                    )
                    seconds, self.run_costs = estimate.seconds, estimate.per_run
                except Exception as err:  # noqa: BLE001 - a probe that fails (blows up) leaves no estimate
                    self.notes.append(("estimate-failed", {"reason": f"{type(err).__name__}: {err}"}))
            mode, reason = auto_mode(len(todo), o.workers, seconds)
        # live bars want frequent steps from the workers; plain lines need one per progress_every
        every = 1.0 if self.progress.live else o.progress_every / 2
        backend = choose_backend(
            mode,
            len(todo),
            self.progress.run_progress,
            workers=o.workers,
            scheduler=o.scheduler,
            progress_every=every,
            dashboard=o.dashboard,
            on_warning=self._warn,
            lost_after=o.lost_after,
            threads=o.threads,
        )
        self.backend_reason = reason  # backend-ready is logged once the folder exists (run)
        return backend

    def _warn(self, text: str) -> None:
        self.log.append("backend-warning", message=text)
        if self.options.quiet:  # a lost worker is worth saying even then
            print(text, file=sys.stderr, flush=True)
        self.progress.print(text)

    def _flush_notes(self, best_effort: bool) -> None:
        """Write triage's log events; ``best_effort`` (nothing to compute): a read-only folder keeps without them."""
        for event, fields in self.notes:
            try:
                self._writing("runlog.jsonl", self.log.append, event, **fields)
            except ResultsWriteError as err:
                if not best_effort:
                    raise
                self.progress.print(f"note: {err.reason}: the run log is not updated ({event} events)")
                break
        self.notes.clear()

    def _open_folder(self, todo: list[PlannedRun], backend, requested: str) -> None:
        """Runs to compute: the folder, its manifest, triage's log events and index entries, the start lines."""
        overrides = getattr(self.experiment, "overrides", ())
        self._writing(f"{self.folder}/", self.folder.mkdir, parents=True, exist_ok=True)
        self.write_manifest()
        self._flush_notes(best_effort=False)
        self._writing(INDEX, self.index.flush)  # entries of files triage had to read
        self._writing(
            "runlog.jsonl",
            self.log.append,
            "sweep-start",
            experiment=self.experiment.name,
            runs=len(self.experiment.sweep.unique_runs),
            kept=len(self.result.outcomes),
            todo=len(todo),
            time=requested,  # backend-ready - this: startup
            **({"overrides": [f"{k}={v!r}" for k, v in overrides]} if overrides else {}),
            **(
                {"sweeps": [axis.item for axis in sweeps]} if (sweeps := getattr(self.experiment, "sweeps", ())) else {}
            ),
        )
        self._writing(
            "runlog.jsonl",
            self.log.append,
            "backend-ready",
            backend=backend.description,
            slots=backend.slots,
            reason=self.backend_reason,
            dashboard=getattr(backend, "dashboard_link", ""),
        )

    def _keep_folder(self) -> None:
        """Nothing to compute: a complete folder (perhaps read-only) gets only what it lacks."""
        try:
            self.write_manifest()  # unchanged: not written
        except ResultsWriteError as err:
            if not (self.folder / MANIFEST).is_file():
                raise
            self.progress.print(f"note: {err.reason}: sweep.json is not updated")  # read-only: keep it
        self._flush_notes(best_effort=True)
        self.index.try_flush()  # a read-only folder: the next reader reads the files again

    def _announce(self, todo: list[PlannedRun], backend, kept: int) -> None:
        """The sweep's first line: its runs, how many are there already, where the rest will run."""
        sweep = self.experiment.sweep
        n_runs = len(sweep.unique_runs)
        shape = " x ".join(f"{a.name} {len(a.labels)}" for a in sweep.axes) or "a single run"
        self.progress.print(
            f"sweep {self.experiment.name}: {n_runs} run{'s' * (n_runs != 1)} "
            f"({shape}) -> {self.folder}/; {kept} already there"
            + (f" ({self.progress.failed} failed, kept)" if self.progress.failed else "")
            + (f"; {len(todo)} to run {backend.description}" if todo else "; nothing to run")
            + (f" ({self.backend_reason})" if todo and self.backend_reason else "")
        )
        if getattr(backend, "dashboard_link", ""):
            self.progress.print(f"dask dashboard: {backend.dashboard_link}")
        elif getattr(backend, "dashboard_note", ""):
            self.progress.print(backend.dashboard_note)

    def run(self) -> SweepResult:
        todo = self.triage()  # reads only: nothing is created before the backend is ready
        kept = len(self.result.outcomes)
        backend = None
        self.backend_reason = ""
        requested = utc_now()  # sweep-start is logged (with this time) once the backend is ready
        if todo:
            _check_writable(self.folder)  # before starting a cluster: an unwritable --out fails at once
            backend = self._backend(todo)
        heartbeat = self.options.heartbeat or max(1.0, min(30.0, self.options.stale_after / 4))
        try:
            if todo:
                self._open_folder(todo, backend, requested)
            else:
                self._keep_folder()
            self._announce(todo, backend, kept)
            if backend is not None:
                with Heartbeat(self.locks, heartbeat):
                    self.loop(backend, todo)
        except BaseException as err:
            if todo and (self.folder / "runlog.jsonl").exists():
                with contextlib.suppress(OSError):  # on a full disk this line may not fit either
                    self.log.append("sweep-interrupted", reason=f"{type(err).__name__}: {err}")
            if isinstance(err, KeyboardInterrupt) and not isinstance(err, SweepInterrupted):
                flying = [
                    f"{t.planned.run_id[:8]} {t.planned.label}".strip() for t in getattr(self, "in_flight", {}).values()
                ]
                raise SweepInterrupted(
                    interrupted_text(self.result.outcomes, flying, len(self.experiment.sweep.unique_runs), self.folder)
                ) from None
            raise
        finally:
            self.progress.close()
            if self._locks is not None:
                self._locks.release_all()
            if backend is not None:
                backend.close()
        if todo:
            counts = collections.Counter(o.status for o in self.result.outcomes)
            self._writing(
                "runlog.jsonl",
                self.log.append,
                "sweep-end",
                **{k: counts.get(k, 0) for k in ("completed", "failed", "error")},
            )
        return self.result


def _check_writable(folder: Path) -> None:
    """Raise the OSError that writing into ``folder`` would (not a directory, no permission); create nothing."""
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(folder))
    if not os.access(existing, os.W_OK | os.X_OK):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(folder))


def _relative_cost(planned: PlannedRun) -> float:
    """Steps x grid points (x py-pde's substeps): the ETA's weight of a run without an estimate."""
    return (
        float(planned.config.time.steps)
        * math.prod(planned.config.grid.shape)
        * getattr(planned.config.stepper, "substeps", 1)
    )


def run_sweep(experiment, options: SweepOptions | None = None) -> SweepResult:
    """Run (or resume) every run of ``experiment`` into its results folder; see the module docstring."""
    return _Runner(experiment, options or SweepOptions()).run()
