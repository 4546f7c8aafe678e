"""What a sweep (or one run) prints while it runs.

On a terminal: live tqdm bars, one for the sweep (runs done / total, ETA, runs
in flight) and one per run in flight, with its step, simulated time
(``t = 3.2/30``), compute time, time left and steps/s, and the state
``compiling`` before its first step and whenever numba compiles for more than
a moment within the steps (kernels compile lazily, on their first call:
10-20 s the first time on a machine). Elsewhere (a pipe, a log file): plain
lines, one per finished run and a progress line per run in flight at most
every ``every`` seconds. Nothing with ``quiet``.

A run's speed and time left come from its own clock, which stands still while
numba compiles (``compute.RunClock``: each progress report carries the run's
compute time since step 0), never from the display's.

The sweep ETA is remaining work / parallel slots, where the remaining work is
the runs not started x a typical run's compute time plus the unfinished part of
the runs in flight (from their own step rate). When the runner gives each run's
relative cost (``expect``: its estimated seconds, or steps x grid points, so
that a study's 1000 x 1000 run and its 128 x 128 runs are not taken for one
another), a run not started costs its share at the seconds per unit of cost of
the runs finished here (else of those in flight); otherwise a typical run is
the median compute time of the runs finished here, else the projection of
those in flight. Only run times enter it, so starting a cluster, compiling and
waiting for workers never inflate it. All times come from ``clock`` (a fake
one in the tests) or from the runs' own reports.

Over 400 lines: the live bars, the plain lines and the ETA are one display
state (runs in flight, their clocks, the finished runs' costs) that every
event updates; splitting them would pass that state between modules.
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import threading
import time
from dataclasses import dataclass


def format_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    if seconds < 10:
        return f"{seconds:.2g}s"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s" if m else f"{s}s"


def _g(x: float) -> str:
    return f"{x:.3g}"


def _width(stream=None) -> dict:
    """tqdm's size: the stream's terminal as it changes, or 100 x 40 where it says 0 x 0 (a bare pty: tqdm
    would draw nothing). The stream's own size, not COLUMNS: tqdm reads the terminal, whatever COLUMNS says."""

    try:
        columns = os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, ValueError, OSError):  # not a file, or not a terminal
        columns = 0
    return {"dynamic_ncols": True} if columns > 0 else {"ncols": 100, "nrows": 40}


def _bar_class():
    """tqdm with a ``stats`` text of ours in its format (``{stats}``): tqdm's own ``{postfix}`` starts with a
    comma, and its elapsed, remaining and rate count every second, compilation included."""
    # deferred, start-up: loads tqdm (importing this module alone does not)
    from tqdm import tqdm

    class Bar(tqdm):
        def __init__(self, *args, stats: str = "", **kwargs):
            self.stats = stats  # before tqdm's first draw
            super().__init__(*args, **kwargs)

        @property
        def format_dict(self):
            return {**super().format_dict, "stats": self.stats}

    return Bar


def _rate_text(rate: float) -> str:
    return "? steps/s" if not math.isfinite(rate) else f"{rate:.0f} steps/s" if rate >= 100 else f"{rate:.3g} steps/s"


def _clock_text(seconds: float) -> str:
    # deferred, start-up: loads tqdm (importing this module alone does not)
    from tqdm import tqdm

    return tqdm.format_interval(seconds) if math.isfinite(seconds) else "?"


@dataclass
class RunState:
    """One run in flight, as the progress display knows it.

    ``seconds``: the run's compute time at its last reported step, from step 0
    on, as the run measured it (numba's compilation excluded: ``RunClock``); runs
    that do not say are timed by the display's clock. ``compiling``: numba
    compiles in this run now (it said so, and has reported no step since).
    """

    label: str
    n_steps: int
    dt: float
    submitted: float
    first_step_at: float | None = None  # the clock at its first step: compiling / waiting before
    step: int = 0
    step_at: float | None = None
    seconds: float | None = None
    compiling: bool = False
    bar: object = None

    @property
    def t_end(self) -> float:
        return self.n_steps * self.dt

    def compute_seconds(self) -> float:
        """Compute time from its first step to its last reported one."""
        if self.seconds is not None:
            return self.seconds
        if self.first_step_at is None or self.step_at is None:
            return math.nan
        return self.step_at - self.first_step_at

    def rate(self) -> float:
        """Steps per second of compute since its first step (nan before two stamps)."""
        seconds = self.compute_seconds()
        if self.step <= 0 or not seconds > 0:
            return math.nan
        return self.step / seconds

    def remaining(self, now: float) -> float:
        """Seconds of compute left (nan if not yet known)."""
        rate = self.rate()
        if not math.isfinite(rate):
            return math.nan
        left = (self.n_steps - self.step) / rate
        if self.compiling:  # the time since its last step went to numba
            return left
        return max(left - (now - self.step_at), 0.0)  # time since its last reported step is spent too

    def projected(self) -> float:
        """Its total compute time, projected from its rate."""
        rate = self.rate()
        return self.n_steps / rate if math.isfinite(rate) else math.nan

    def text(self, now: float) -> str:
        if self.first_step_at is None:
            what = "compiling" if self.compiling else "compiling / waiting"
            return f"{what}, {format_duration(now - self.submitted)} so far"
        rate = self.rate()
        head = (
            f"step {self.step}/{self.n_steps} ({100 * self.step / max(self.n_steps, 1):.0f}%), "
            f"t = {_g(self.step * self.dt)}/{_g(self.t_end)}, "
        )
        if self.compiling:
            return head + "compiling"
        return head + (
            f"{rate:.3g} steps/s, ETA {format_duration(self.remaining(now))}" if math.isfinite(rate) else "starting"
        )

    def bar_stats(self, now: float) -> str:
        """The run bar's text after the step count: simulated time, [compute time<left, speed]."""
        if self.first_step_at is None or self.compiling:
            return (
                f"t = {_g(self.step * self.dt)}/{_g(self.t_end)}, " if self.first_step_at is not None else ""
            ) + "compiling"
        return (
            f"t = {_g(self.step * self.dt)}/{_g(self.t_end)} "
            f"[{_clock_text(self.compute_seconds())}<{_clock_text(self.remaining(now))}, {_rate_text(self.rate())}]"
        )


class Progress:
    """The display of a sweep: live bars on a terminal, plain lines elsewhere, nothing if ``quiet``.

    The runner calls ``counted`` (a kept result), ``started`` (submitted),
    ``run_progress`` (a step of a run in flight: from any thread),
    ``finished`` and ``close``. ``live`` defaults to ``stream.isatty()``.
    """

    def __init__(
        self,
        stream,
        total: int,
        every: float = 10.0,
        quiet: bool = False,
        *,
        live: bool | None = None,
        clock=time.monotonic,
        name: str = "sweep",
        sweep_bar: bool = True,
    ):
        self.stream = stream
        self.total = total
        self.every = every
        self.quiet = quiet
        self.clock = clock
        self.name = name
        if live is None:
            isatty = getattr(stream, "isatty", None)
            live = bool(isatty and isatty())
        self.live = live and not quiet
        self.show_sweep_bar = sweep_bar
        self.done = self.failed = 0
        self.computed = 0
        self.slots = 1
        self.durations: list[float] = []  # compute time (first step to result) of the runs finished here
        self.costs: dict[str, float] = {}  # relative cost of each run to compute (``expect``)
        self.not_started: dict[str, float] = {}  # those of them not yet started: their costs
        self.finished_cost: list[tuple[float, float]] = []  # (compute time, cost) of finished runs
        self.running: dict[str, RunState] = {}
        self._last_lines = clock()  # the first plain progress line after ``every`` s: short runs get none
        self._last_draw = -math.inf
        self._bar = None
        self._lock = threading.RLock()

    # -- output

    def print(self, text: str) -> None:
        if self.quiet:
            return
        with self._lock:
            if self.live:
                # deferred, start-up: loads tqdm (importing this module alone does not)
                from tqdm import tqdm

                tqdm.write(text, file=self.stream)
            else:
                print(text, file=self.stream, flush=True)

    def _sweep_bar(self):
        if self._bar is None and self.live and self.show_sweep_bar:
            self._bar = _bar_class()(
                total=self.total,
                initial=self.done + self.failed,
                desc=self.name,
                unit="run",
                file=self.stream,
                position=0,
                leave=True,
                **_width(self.stream),
                stats=self._sweep_postfix(self.clock()),
                bar_format="{desc}: {n_fmt}/{total_fmt} " + _runs(self.total) + " |{bar}| {stats}",
            )
        return self._bar

    def _run_bar(self, rid: str, state: RunState):
        # the sweep bar first (position 0); run bars take the next free positions
        self._sweep_bar()
        desc = state.label if not self.show_sweep_bar else f"{rid[:8]} {state.label}".strip()
        bar = _bar_class()(
            total=state.n_steps,
            desc=desc,
            unit="step",
            file=self.stream,
            leave=not self.show_sweep_bar,
            mininterval=0,
            miniters=1,  # drawn when run_progress says
            **_width(self.stream),
            bar_format="{desc} |{bar}| {n_fmt}/{total_fmt} {stats}",
            stats=state.bar_stats(state.submitted),
        )
        return bar

    def _draw_run(self, state: RunState, now: float) -> None:
        bar = state.bar
        if bar is not None:
            bar.stats = state.bar_stats(now)
            bar.update(state.step - bar.n) if state.step != bar.n else bar.refresh()

    def _sweep_postfix(self, now: float) -> str:
        remaining = self.total - self.done - self.failed
        parts = [
            f"done {self.done}",
            f"failed {self.failed}",
            f"in flight {len(self.running)}",
            f"ETA {format_duration(self.eta(now)) if remaining else '0s'}",
        ]
        return ", ".join(parts)

    def _redraw_sweep(self, now: float) -> None:
        bar = self._sweep_bar()
        if bar is not None:
            bar.n = self.done + self.failed
            bar.stats = self._sweep_postfix(now)
            bar.refresh()

    # -- the ETA

    def expect(self, costs: dict[str, float]) -> None:
        """The relative cost (any unit, e.g. steps x grid points) of each run this sweep is to compute."""
        with self._lock:
            self.costs.update(costs)
            self.not_started.update(costs)

    def seconds_per_cost(self) -> float:
        """Compute seconds per unit of cost: the runs finished here, else the projection of those in flight."""
        if self.finished_cost:
            return sum(d for d, _ in self.finished_cost) / sum(c for _, c in self.finished_cost)
        rates = [s.projected() / self.costs[rid] for rid, s in self.running.items() if rid in self.costs]
        rates = [r for r in rates if math.isfinite(r)]
        return statistics.median(rates) if rates else math.nan

    def _not_started_work(self, not_started: int, per_cost: float, typical: float) -> float:
        """Seconds of compute for the runs not started: by their costs when every one is known."""
        if not_started == 0:
            return 0.0
        if len(self.not_started) == not_started and math.isfinite(per_cost):
            return per_cost * sum(self.not_started.values())
        return not_started * typical

    def typical(self) -> float:
        """A typical run's compute time: median of the finished ones, else the projection of those in flight."""
        if self.durations:
            return statistics.median(self.durations)
        projected = [s.projected() for s in self.running.values()]
        projected = [p for p in projected if math.isfinite(p)]
        return statistics.median(projected) if projected else math.nan

    def eta(self, now: float | None = None) -> float:
        """Seconds until the sweep ends: remaining work over the parallel slots (see the module docstring)."""
        now = self.clock() if now is None else now
        typical = self.typical()
        per_cost = self.seconds_per_cost()
        not_started = max(self.total - self.done - self.failed - len(self.running), 0)
        in_flight = []
        for rid, state in self.running.items():
            left = state.remaining(now)
            if not math.isfinite(left):  # compiling, or queued at the scheduler: a whole run
                left = per_cost * self.costs[rid] if rid in self.costs and math.isfinite(per_cost) else typical
            in_flight.append(left)
        if not_started == 0 and not in_flight:
            return 0.0
        work = self._not_started_work(not_started, per_cost, typical) + sum(in_flight)
        slots = max(1, min(self.slots, not_started + len(in_flight)))
        # no earlier than the longest run in flight ends
        return max(work / slots, max(in_flight, default=0.0))

    # -- events

    def counted(self, outcome) -> None:
        """A kept or finished run: counts only."""
        if outcome.status == "completed":
            self.done += 1
        else:
            self.failed += 1

    def started(self, rid: str, label: str, n_steps: int = 0, dt: float = math.nan) -> None:
        with self._lock:
            state = RunState(label, n_steps, dt, self.clock())
            self.not_started.pop(rid, None)
            self.running[rid] = state
            if self.live:
                state.bar = self._run_bar(rid, state)

    def run_progress(self, rid: str, step: int, n: int, seconds: float | None = None, compiling: bool = False) -> None:
        """Step ``step`` of ``n`` of a run in flight (called from the runner's or dask's thread).

        ``seconds``: the run's compute time since step 0 (compilation excluded), if it measures it;
        ``compiling``: numba starts compiling in the run (after step ``step``).
        """
        if self.quiet:
            return
        with self._lock:
            now = self.clock()
            state = self.running.get(rid)
            if state is None:
                return
            if compiling:
                if state.compiling:
                    return
                state.compiling = True
                if self.live:
                    self._draw_run(state, now)
                return
            state.compiling = False
            state.n_steps = n
            state.step, state.step_at = step, now
            state.seconds = seconds
            if state.first_step_at is None:
                state.first_step_at = now
                if state.bar is not None:
                    state.bar.stats = state.bar_stats(now)
                    state.bar.reset(total=n)
            if self.live:
                if now - self._last_draw < 0.2 and step < n:
                    return
                self._last_draw = now
                self._draw_run(state, now)
                self._redraw_sweep(now)
            elif now - self._last_lines >= self.every:
                self._last_lines = now
                for other, s in self.running.items():
                    self.print(f"      running  {other}  {s.label or '-'}  {s.text(now)}")
                if self.show_sweep_bar:
                    self.print(f"      {self.name}: {self._sweep_postfix(now)}")

    def finished(self, outcome, slots: int | None = None) -> None:
        with self._lock:
            now = self.clock()
            if slots is not None:
                self.slots = slots
            state = self.running.pop(outcome.run_id, None)
            self.not_started.pop(outcome.run_id, None)
            if state is not None and state.bar is not None:
                state.bar.close()
            self.counted(outcome)
            if not outcome.by_other:
                self.computed += 1
                duration = getattr(outcome, "compute_time", math.nan)  # the run's own clock: no compilation
                if not math.isfinite(duration) and state is not None and state.first_step_at is not None:
                    duration = now - state.first_step_at
                if not math.isfinite(duration) and math.isfinite(outcome.wall_time):
                    duration = outcome.wall_time
                if math.isfinite(duration):
                    self.durations.append(duration)
                    if outcome.status == "completed" and self.costs.get(outcome.run_id, 0) > 0:
                        self.finished_cost.append((duration, self.costs[outcome.run_id]))
            remaining = self.total - self.done - self.failed
            n = self.done + self.failed
            width = len(str(self.total))
            line = (
                f"[{n:>{width}}/{self.total}] {outcome.status:<9} {outcome.wall_time:8.2f} s  {outcome.run_id}  "
                f"{outcome.label or '-'}  | done {self.done}, failed {self.failed}, remaining {remaining}, "
                f"ETA {format_duration(self.eta(now)) if remaining else '0s'}"
            )
            if outcome.by_other:
                line += "  (computed by another runner)"
            if outcome.failure_reason:
                line += "  (" + " ".join(outcome.failure_reason.split()) + ")"
            if self._bar is not None:  # tqdm.write below redraws the bars as they are: the sweep bar up to date
                self._bar.n = self.done + self.failed
                self._bar.stats = self._sweep_postfix(now)
            self.print(line)

    def close(self) -> None:
        """Close the bars, each drawn once more as it stands (a run that ended is not 'compiling')."""
        with self._lock:
            now = self.clock()
            for state in self.running.values():
                if state.bar is not None:
                    state.compiling = False
                    state.bar.stats = state.bar_stats(now)
                    state.bar.close()
            if self._bar is not None:
                self._bar.n = self.done + self.failed
                self._bar.stats = self._sweep_postfix(now)
                self._bar.close()
                self._bar = None


def run_display(config, stream=None, label: str = "", live: bool | None = None):
    """(callback, close) showing one run's progress: a tqdm bar on a terminal (``run_scene(progress=True)``).

    ``callback(step, n_steps)`` is ``simulate.run``'s progress; given to ``compute_run`` it also gets the
    run's compute time and its compilations from the run's clock. Until ``close()`` a ``CompileWatch``
    keeps numba's compilation out of the times shown and says "compiling" while numba compiles.
    """

    # deferred, start-up: loads numba and scipy (importing this module alone does not)
    from ..model.compile_watch import CompileWatch

    display = Progress(stream or sys.stderr, 1, every=10.0, live=live, name=label or config.name, sweep_bar=False)
    display.started("run", label or config.name, config.time.steps, config.time.dt)
    first: list[float] = []
    watch = CompileWatch(on_start=lambda: display.run_progress("run", 0, config.time.steps, compiling=True))

    def callback(step: int, n: int, seconds: float | None = None, compiling: bool = False) -> None:
        if seconds is None:  # called by simulate.run: the watch's clock
            now = watch.compute_wall()
            first[:] = first or [now]
            seconds = now - first[0]
        display.run_progress("run", step, n, seconds, compiling)

    def close() -> None:
        watch.__exit__(None, None, None)
        display.close()

    watch.__enter__()
    return callback, close


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a sweep: the message says what finished, what did not, and where the results are."""


def interrupted_text(outcomes, in_flight: list[str], total: int, folder) -> str:
    """What an interrupted sweep leaves: runs done (computed now or kept), lost in flight, not started."""
    kept = sum(o.skipped for o in outcomes)
    computed = [o for o in outcomes if not o.skipped]
    failed = sum(o.status != "completed" for o in computed)
    started = len(outcomes) + len(in_flight)
    parts = [
        f"{len(outcomes)} of {total} {_runs(total)} done ({len(computed)} computed now"
        + (f", {failed} of them failed or in error" if failed else "")
        + f", {kept} kept from before)"
    ]
    if in_flight:
        shown = ", ".join(in_flight[:3]) + (" ..." if len(in_flight) > 3 else "")
        parts.append(f"{len(in_flight)} in flight stopped, not written ({shown})")
    parts.append(f"{max(total - started, 0)} not started")
    return f"interrupted: {'; '.join(parts)}. The results so far are in {folder}/"


def _runs(n: int) -> str:
    return "run" if n == 1 else "runs"
