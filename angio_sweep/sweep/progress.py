"""What a sweep (or one run) prints while it runs.

On a terminal: live tqdm bars, one for the sweep (runs done / total, ETA, runs
in flight) and one per run in flight, with its step, simulated time
(``t = 3.2/30``), steps/s and ETA, and the state ``compiling`` until its first
step (numba compiles the kernels then: 10-20 s the first time in a process).
Elsewhere (a pipe, a log file): plain lines, one per finished run and a
progress line per run in flight at most every ``every`` seconds. Nothing with
``quiet``.

The sweep ETA is remaining work / parallel slots, where the remaining work is
the runs not started x a typical run's compute time plus the unfinished part of
the runs in flight (from their own step rate). When the runner gives each run's
relative cost (``expect``: steps x grid points, so that a study's 1000 x 1000
run and its 128 x 128 runs are not taken for one another), a run not started
costs its share at the seconds per unit of cost of the runs finished here (else
of those in flight); otherwise a typical run is the median compute time (first
step to result) of the runs finished here, else the projection of those in
flight. Only run times enter it, so starting a cluster, compiling and waiting
for workers never inflate it. All times come from ``clock`` (a fake one in the
tests).
"""

from __future__ import annotations

import math
import statistics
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


def _width() -> dict:
    """tqdm's size: the terminal's as it changes, or 100 x 40 where it says 0 x 0 (a bare pty shows no bar)."""
    import shutil

    return {"dynamic_ncols": True} if shutil.get_terminal_size((0, 0)).columns > 0 else {"ncols": 100, "nrows": 40}


@dataclass
class RunState:
    """One run in flight, as the progress display knows it."""

    label: str
    n_steps: int
    dt: float
    submitted: float
    first_step_at: float | None = None  # the clock at its first step: compiling / waiting before
    step: int = 0
    step_at: float | None = None
    bar: object = None

    @property
    def t_end(self) -> float:
        return self.n_steps * self.dt

    def rate(self) -> float:
        """Steps per second since its first step (nan before two stamps)."""
        if self.first_step_at is None or self.step_at is None or self.step <= 0:
            return math.nan
        dt = self.step_at - self.first_step_at
        return self.step / dt if dt > 0 else math.nan

    def remaining(self, now: float) -> float:
        """Seconds of compute left (nan if not yet known)."""
        rate = self.rate()
        if not math.isfinite(rate):
            return math.nan
        left = (self.n_steps - self.step) / rate
        return max(left - (now - self.step_at), 0.0)  # time since its last reported step is spent too

    def projected(self) -> float:
        """Its total compute time, projected from its rate."""
        rate = self.rate()
        return self.n_steps / rate if math.isfinite(rate) else math.nan

    def text(self, now: float) -> str:
        if self.first_step_at is None:
            return f"compiling / waiting, {format_duration(now - self.submitted)} so far"
        rate = self.rate()
        return (
            f"step {self.step}/{self.n_steps} ({100 * self.step / max(self.n_steps, 1):.0f}%), "
            f"t = {_g(self.step * self.dt)}/{_g(self.t_end)}, "
            + (f"{rate:.3g} steps/s, ETA {format_duration(self.remaining(now))}" if math.isfinite(rate) else "starting")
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
                from tqdm import tqdm

                tqdm.write(text, file=self.stream)
            else:
                print(text, file=self.stream, flush=True)

    def _sweep_bar(self):
        if self._bar is None and self.live and self.show_sweep_bar:
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.total,
                initial=self.done + self.failed,
                desc=self.name,
                unit="run",
                file=self.stream,
                position=0,
                leave=True,
                **_width(),
                bar_format="{desc}: {n_fmt}/{total_fmt} runs |{bar}|{postfix}",
            )
        return self._bar

    def _run_bar(self, rid: str, state: RunState):
        from tqdm import tqdm

        # the sweep bar first (position 0); run bars take the next free positions
        self._sweep_bar()
        desc = state.label if not self.show_sweep_bar else f"{rid[:8]} {state.label}".strip()
        return tqdm(
            total=state.n_steps,
            desc=desc,
            unit="step",
            file=self.stream,
            leave=not self.show_sweep_bar,
            mininterval=0,
            miniters=1,
            **_width(),  # drawn when run_progress says (every 0.2 s)
            bar_format="{desc} |{bar}| {n_fmt}/{total_fmt}{postfix} [{elapsed}<{remaining}, {rate_fmt}]",
        )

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
            bar.set_postfix_str(self._sweep_postfix(now), refresh=False)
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
            if self.live:
                state.bar = self._run_bar(rid, state)
                state.bar.set_postfix_str("compiling", refresh=True)
            self.running[rid] = state

    def run_progress(self, rid: str, step: int, n: int) -> None:
        """Step ``step`` of ``n`` of a run in flight (called from the runner's or dask's thread)."""
        if self.quiet:
            return
        with self._lock:
            now = self.clock()
            state = self.running.get(rid)
            if state is None:
                return
            if state.first_step_at is None:
                state.first_step_at = now
                if state.bar is not None:
                    state.bar.reset(total=n)  # the bar's clock starts at the first step, not at compilation
            state.n_steps = n
            state.step, state.step_at = step, now
            if self.live:
                if now - self._last_draw < 0.2 and step < n:
                    return
                self._last_draw = now
                bar = state.bar
                if bar is not None:
                    bar.set_postfix_str(f"t = {_g(step * state.dt)}/{_g(state.t_end)}", refresh=False)
                    bar.update(step - bar.n)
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
                duration = math.nan
                if state is not None and state.first_step_at is not None:
                    duration = now - state.first_step_at
                elif math.isfinite(outcome.wall_time):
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
            self.print(line)
            if self.live:
                self._redraw_sweep(now)

    def close(self) -> None:
        with self._lock:
            for state in self.running.values():
                if state.bar is not None:
                    state.bar.close()
            if self._bar is not None:
                self._redraw_sweep(self.clock())
                self._bar.close()
                self._bar = None


def run_display(config, stream=None, label: str = "", live: bool | None = None):
    """(callback, close) showing one run's progress: a tqdm bar on a terminal (``run_scene(progress=True)``)."""
    import sys

    display = Progress(stream or sys.stderr, 1, every=10.0, live=live, name=label or config.name, sweep_bar=False)
    display.started("run", label or config.name, config.time.steps, config.time.dt)
    return (lambda step, n: display.run_progress("run", step, n)), display.close
