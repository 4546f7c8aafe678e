"""Computing one run, wherever it runs: the clock that stamps each step and enforces a budget, numba's
threads, and the dask worker's side (progress reported as worker events)."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable

import numpy as np

PROGRESS_TOPIC = "angio-sweep-progress"


class BudgetExceeded(RuntimeError):
    """A run took more compute than its budget allows (recorded as a failure; studies call its kind 'budget')."""


class RunClock:
    """Progress callback of ``simulate.run``: stamps the clocks at each step, enforces the budget.

    The tracker calls it once per step, from step 0 on (after the set-up); the
    clocks it stamps stand still while numba compiles (``CompileWatch``, installed
    with ``with clock:``), since numba compiles lazily within the steps too. So
    ``elapsed(steps)`` (wall clock) and ``elapsed_cpu(steps)`` (process CPU time,
    all threads) are pure stepping cost, and so is the budget (wall clock).
    ``forward(step, n_steps, seconds, compiling)`` (optional) gets every call,
    ``seconds`` being the compute time since step 0, and a call with
    ``compiling=True`` when numba starts compiling (the runner's progress).
    ``watch`` (a ``CompileWatch``) is injectable for tests.
    """

    def __init__(
        self, n_steps: int, budget: float | None = None, forward: Callable[..., None] | None = None, watch=None
    ):
        # deferred, start-up: loads numba and scipy (importing this module alone does not)
        from ..model.compile_watch import CompileWatch

        self.stamps = np.full(n_steps + 1, np.nan)
        self.cpu = np.full(n_steps + 1, np.nan)
        self.budget = math.inf if budget is None else float(budget)
        self.forward = forward
        self.start: float | None = None
        self.cpu_start: float | None = None
        self.step = 0
        self.n_steps = n_steps
        self.watch = watch if watch is not None else CompileWatch(on_start=self._compiling)

    def __enter__(self) -> RunClock:
        self.watch.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self.watch.__exit__(*exc)

    def _compiling(self) -> None:
        if self.forward is not None and self.start is not None:
            with contextlib.suppress(Exception):  # progress is a nicety: never let it fail a run
                self.forward(self.step, self.n_steps, self.seconds(), True)

    def seconds(self) -> float:
        """Compute time (wall clock, compilation excluded) since step 0."""
        return self.watch.compute_wall() - self.start if self.start is not None else 0.0

    def __call__(self, step: int, n_steps: int) -> None:
        now = self.watch.compute_wall()
        cpu = self.watch.compute_cpu()
        if self.start is None:
            self.start = now
            self.cpu_start = cpu
        self.step, self.n_steps = step, n_steps
        if 0 <= step < self.stamps.size:
            self.stamps[step] = now
            self.cpu[step] = cpu
        if now - self.start > self.budget:
            raise BudgetExceeded(f"compute budget of {self.budget:g} s exceeded at step {step} of {n_steps}")
        if self.forward is not None:
            self.forward(step, n_steps, now - self.start, False)

    def elapsed(self, steps) -> np.ndarray:
        steps = np.asarray(steps, dtype=np.int64)
        return self.stamps[steps] - (self.start if self.start is not None else np.nan)

    def elapsed_cpu(self, steps) -> np.ndarray:
        steps = np.asarray(steps, dtype=np.int64)
        return self.cpu[steps] - (self.cpu_start if self.cpu_start is not None else np.nan)

    def annotate(self, ds) -> None:
        """Add ``elapsed`` and ``elapsed_cpu`` over the field snapshots of a run's dataset, and their totals
        as attributes (``compute_time``, ``compute_cpu_time``)."""
        # deferred, start-up: loads xarray (importing this module alone does not)
        import xarray as xr

        steps = ds["step"].values
        elapsed, elapsed_cpu = self.elapsed(steps), self.elapsed_cpu(steps)
        ds.update(
            {  # one update of two Variables: a third of the time of two ds[name] = (dims, data, attrs)
                "elapsed": xr.Variable(
                    "time",
                    elapsed,
                    {
                        "long_name": "compute time from step 0 to this snapshot, s (wall clock; no set-up, no compilation)",
                        "units": "s",
                    },
                ),
                "elapsed_cpu": xr.Variable(
                    "time",
                    elapsed_cpu,
                    {
                        "long_name": "process CPU time from step 0 to this snapshot, s (all threads; no set-up, "
                        "no compilation)",
                        "units": "s",
                    },
                ),
            }
        )
        ds.attrs["compute_time"] = float(elapsed[-1]) if elapsed.size else math.nan
        ds.attrs["compute_cpu_time"] = float(elapsed_cpu[-1]) if elapsed_cpu.size else math.nan
        if math.isfinite(self.budget):
            ds.attrs["budget"] = self.budget


def compute_run(
    config, attrs: dict, progress: Callable[..., None] | None = None, budget: float | None = None, trackers=()
):
    """Simulate one configuration and return its dataset with the runner's provenance attributes.

    Every run file gets the compute time to each snapshot (``elapsed``, numba's
    compilation excluded); past ``budget`` seconds of it the run stops and is
    recorded as failed. ``progress(step, n_steps, seconds, compiling)``: see ``RunClock``. ``trackers``:
    py-pde trackers after the cell tracker (``simulation.pypde_trackers``), named in the result's ``pypde_trackers``.
    """
    from ..simulation.simulate import run  # deferred: py-pde is slow to import and planning needs none of it

    cpu0 = time.thread_time()
    with RunClock(config.time.steps, budget, progress) as clock:
        ds = run(config, progress=clock, **({"trackers": trackers} if trackers else {}))
    clock.annotate(ds)
    ds.attrs.update(attrs)
    if trackers:
        ds.attrs["pypde_trackers"] = "; ".join(t.text() if hasattr(t, "text") else str(t) for t in trackers)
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
    # deferred, start-up: loads numba and scipy (importing this module alone does not)
    import numba

    if threads is not None:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    return numba.get_num_threads()


def _dask_compute(
    config, attrs: dict, every: float, numba_threads: int | None = None, budget: float | None = None, trackers=()
):
    """``compute_run`` in a dask worker, reporting progress to the client through worker events."""
    # deferred, start-up: loads dask and distributed (importing this module alone does not)
    from distributed import get_worker

    share_numba_threads(numba_threads)
    worker = get_worker()
    rid = attrs["run_id"]
    last = [0.0, False]  # when the last event was sent, and whether it said "compiling"

    def progress(step: int, n: int, seconds: float, compiling: bool) -> None:
        now = time.monotonic()
        if now - last[0] >= every or (compiling and not last[1]):  # the start of a compilation at once
            last[0], last[1] = now, compiling
            with contextlib.suppress(Exception):  # progress is a nicety: never let it fail a run
                worker.log_event(
                    PROGRESS_TOPIC, {"run_id": rid, "step": step, "n": n, "seconds": seconds, "compiling": compiling}
                )

    return compute_run(config, attrs, progress, budget, trackers)
