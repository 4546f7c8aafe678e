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

    The tracker calls it once per step after compilation and set-up, so
    ``elapsed(steps)`` (wall clock) and ``elapsed_cpu(steps)`` (process CPU
    time, all threads) are pure stepping cost. The budget is wall clock.
    ``forward`` (optional) gets every call too (the runner's progress).
    """

    def __init__(self, n_steps: int, budget: float | None = None, forward: Callable[[int, int], None] | None = None):
        self.stamps = np.full(n_steps + 1, np.nan)
        self.cpu = np.full(n_steps + 1, np.nan)
        self.budget = math.inf if budget is None else float(budget)
        self.forward = forward
        self.start: float | None = None
        self.cpu_start: float | None = None

    def __call__(self, step: int, n_steps: int) -> None:
        now = time.perf_counter()
        if self.start is None:
            self.start = now
            self.cpu_start = time.process_time()
        if 0 <= step < self.stamps.size:
            self.stamps[step] = now
            self.cpu[step] = time.process_time()
        if now - self.start > self.budget:
            raise BudgetExceeded(f"compute budget of {self.budget:g} s exceeded at step {step} of {n_steps}")
        if self.forward is not None:
            self.forward(step, n_steps)

    def elapsed(self, steps) -> np.ndarray:
        steps = np.asarray(steps, dtype=np.int64)
        return self.stamps[steps] - (self.start if self.start is not None else np.nan)

    def elapsed_cpu(self, steps) -> np.ndarray:
        steps = np.asarray(steps, dtype=np.int64)
        return self.cpu[steps] - (self.cpu_start if self.cpu_start is not None else np.nan)

    def annotate(self, ds) -> None:
        """Add ``elapsed`` and ``elapsed_cpu`` over the field snapshots of a run's dataset."""
        import xarray as xr

        steps = ds["step"].values
        ds.update(
            {  # one update of two Variables: a third of the time of two ds[name] = (dims, data, attrs)
                "elapsed": xr.Variable(
                    "time",
                    self.elapsed(steps),
                    {
                        "long_name": "wall-clock time from step 0 to this snapshot (no set-up, no compilation)",
                        "units": "s",
                    },
                ),
                "elapsed_cpu": xr.Variable(
                    "time",
                    self.elapsed_cpu(steps),
                    {"long_name": "process CPU time (all threads) from step 0 to this snapshot", "units": "s"},
                ),
            }
        )
        if math.isfinite(self.budget):
            ds.attrs["budget"] = self.budget


def compute_run(config, attrs: dict, progress: Callable[[int, int], None] | None = None, budget: float | None = None):
    """Simulate one configuration and return its dataset with the runner's provenance attributes.

    Every run file gets the compute time to each snapshot (``elapsed``); past
    ``budget`` seconds the run stops and is recorded as failed.
    """
    from ..simulation.simulate import run  # deferred: py-pde is slow to import and planning needs none of it

    cpu0 = time.thread_time()
    clock = RunClock(config.time.steps, budget, progress)
    ds = run(config, progress=clock)
    clock.annotate(ds)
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


def _dask_compute(config, attrs: dict, every: float, numba_threads: int | None = None, budget: float | None = None):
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

    return compute_run(config, attrs, progress, budget)
