"""The sweep's progress display: its ETA on a fake clock, plain lines off a terminal, live bars, quiet."""

from __future__ import annotations

import io
import math

import pytest

from angio_sweep.sweep.progress import Progress, format_duration
from angio_sweep.sweep.runner import RunOutcome


class FakeClock:
    def __init__(self, t: float = 0.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


def outcome(rid: str, status: str = "completed", wall_time: float = 1.0, by_other: bool = False) -> RunOutcome:
    return RunOutcome(rid, None, status, wall_time, label=f"label-{rid}", by_other=by_other)


def test_eta_counts_runs_in_flight_and_not_started_never_the_start_up():
    clock = FakeClock(0.0)
    progress = Progress(io.StringIO(), total=5, clock=clock, live=False)
    progress.slots = 2
    clock.t = 100.0  # a cluster took 100 s to start: nothing of it may enter the ETA
    progress.started("A", "a", n_steps=100, dt=0.01)
    progress.started("B", "b", n_steps=100, dt=0.01)
    assert math.isnan(progress.eta())  # nothing known yet: no guess
    clock.t = 110.0  # both compiled for 10 s; their first steps now
    progress.run_progress("A", 0, 100)
    progress.run_progress("B", 0, 100)
    clock.t = 120.0
    progress.run_progress("A", 50, 100)  # 5 steps/s: 10 s left, 20 s in all
    progress.run_progress("B", 25, 100)  # 2.5 steps/s: 30 s left, 40 s in all
    # typical run = median of the projections (20, 40) = 30 s; work = 3 x 30 + 10 + 30 = 130 s over 2 slots
    assert progress.eta() == pytest.approx(65.0)

    clock.t = 130.0
    progress.finished(outcome("A"), slots=2)  # computed from its first step: 20 s, the typical run now
    assert progress.durations == [pytest.approx(20.0)]
    progress.started("C", "c", n_steps=100, dt=0.01)
    # not started 2 x 20 + B's 30 s less the 10 s since its last step + C (compiling: a whole typical run) 20
    assert progress.eta() == pytest.approx((2 * 20 + 20 + 20) / 2)


def test_eta_weighs_the_runs_not_started_by_their_cost():
    # a study: one big run (cost 1000) and three small ones (cost 10 each), on one slot
    clock = FakeClock(0.0)
    progress = Progress(io.StringIO(), total=4, clock=clock, live=False)
    progress.expect({"big": 1000.0, "s1": 10.0, "s2": 10.0, "s3": 10.0})
    progress.started("big", "big", n_steps=100, dt=0.01)
    progress.run_progress("big", 0, 100)
    clock.t = 50.0
    progress.run_progress("big", 50, 100)  # 1 step/s: 100 s in all, 0.1 s per unit of cost
    # 50 s left + the small ones at 0.1 s a unit (not the median run, 100 s each: 350 s)
    assert progress.eta() == pytest.approx(50.0 + 3 * 10 * 0.1)
    clock.t = 100.0
    progress.finished(outcome("big"), slots=1)
    progress.started("s1", "s1", n_steps=10, dt=0.01)  # compiling: its share of the cost
    assert progress.eta() == pytest.approx(3 * 10 * 0.1)
    # a failed run's time says nothing of the cost of the others
    progress.finished(outcome("s1", status="failed"), slots=1)
    assert progress.finished_cost == [(pytest.approx(100.0), 1000.0)]
    assert progress.eta() == pytest.approx(2 * 10 * 0.1)


def test_eta_without_every_cost_falls_back_to_the_median_run():
    clock = FakeClock(0.0)
    progress = Progress(io.StringIO(), total=3, clock=clock, live=False)
    progress.expect({"A": 100.0})  # B and C unknown
    progress.started("A", "a", n_steps=10, dt=0.01)
    progress.run_progress("A", 0, 10)
    clock.t = 20.0
    progress.finished(outcome("A"), slots=1)
    assert progress.eta() == pytest.approx(2 * 20.0)


def test_eta_is_never_before_the_longest_run_in_flight_ends():
    clock = FakeClock(0.0)
    progress = Progress(io.StringIO(), total=1, clock=clock, live=False)
    progress.slots = 4
    progress.started("A", "a", n_steps=1000, dt=0.01)
    progress.run_progress("A", 0, 1000)
    clock.t = 10.0
    progress.run_progress("A", 100, 1000)  # 10 steps/s: 90 s left
    assert progress.eta() == pytest.approx(90.0)


def test_a_run_computed_by_another_runner_gives_no_duration():
    clock = FakeClock(0.0)
    progress = Progress(io.StringIO(), total=2, clock=clock, live=False)
    progress.finished(outcome("X", by_other=True))
    assert progress.durations == [] and progress.done == 1


def test_plain_lines_off_a_terminal_at_most_every_n_seconds():
    clock = FakeClock(0.0)
    stream = io.StringIO()
    progress = Progress(stream, total=2, every=10.0, clock=clock)  # a StringIO is not a terminal
    assert not progress.live
    progress.started("run1", "mu=1", n_steps=100, dt=0.3)
    progress.run_progress("run1", 0, 100)
    clock.t = 5.0
    progress.run_progress("run1", 20, 100)
    assert stream.getvalue() == ""  # under 10 s: no progress line
    clock.t = 10.5
    progress.run_progress("run1", 40, 100)
    text = stream.getvalue()
    assert "running  run1  mu=1  step 40/100 (40%), t = 12/30, 3.81 steps/s, ETA 16s" in text
    # the sweep: 1 run not started x 26 s (the projection of run1) + run1's 16 s left
    assert "sweep: done 0, failed 0, in flight 1, ETA 42s" in text
    clock.t = 12.0
    progress.run_progress("run1", 45, 100)
    assert stream.getvalue() == text  # at most one every 10 s
    clock.t = 25.0
    progress.finished(outcome("run1", wall_time=25.0))
    last = stream.getvalue().splitlines()[-1]
    assert last.startswith("[1/2] completed") and "remaining 1, ETA 25s" in last


def test_compiling_is_a_state_of_its_own():
    clock = FakeClock(0.0)
    stream = io.StringIO()
    progress = Progress(stream, total=1, every=10.0, clock=clock)
    progress.started("run1", "", n_steps=100, dt=0.1)
    clock.t = 12.0
    progress.run_progress("other", 0, 100)  # an unknown run's event draws nothing
    assert stream.getvalue() == ""
    assert progress.running["run1"].text(clock.t) == "compiling / waiting, 12s so far"


def test_live_bars_show_compiling_simulated_time_and_speed():
    clock = FakeClock(0.0)
    stream = io.StringIO()
    progress = Progress(stream, total=3, clock=clock, live=True, name="paper")
    progress.started("abcdef0123456789", "mu=10", n_steps=50, dt=0.1)
    assert "compiling" in stream.getvalue()
    for step in range(51):
        clock.t = 1.0 + step * 0.5
        progress.run_progress("abcdef0123456789", step, 50)
    progress.finished(outcome("abcdef0123456789"), slots=1)
    progress.close()
    text = stream.getvalue()
    assert "abcdef01 mu=10" in text and "t = 5/5" in text and "steps/s" in text
    assert "paper: 1/3 runs" in text and "ETA" in text
    assert "[1/3] completed" in text  # the finished line, written above the bars


def test_quiet_prints_nothing():
    stream = io.StringIO()
    progress = Progress(stream, total=1, quiet=True, live=True)
    progress.started("r", "x", n_steps=10, dt=1.0)
    for step in range(11):
        progress.run_progress("r", step, 10)
    progress.finished(outcome("r"))
    progress.close()
    assert stream.getvalue() == ""


@pytest.mark.parametrize("seconds, text", [(3.25, "3.2s"), (65, "1m05s"), (7300, "2h01m"), (math.nan, "?")])
def test_format_duration(seconds, text):
    assert format_duration(seconds) == text


def test_run_scene_takes_progress():
    from angio_sweep.api import run_scene

    tiny = {
        "grid": {"shape": [16, 16]},
        "time": {"t_end": 0.01},
        "output": {"field_interval": 0.01, "cell_interval": 0.01},
    }
    steps = []
    ds = run_scene("tumour", progress=lambda step, n: steps.append((step, n)), **tiny)
    assert ds.attrs["status"] == "completed" and steps == [(k, 5) for k in range(6)]
    assert run_scene("tumour", progress=True, **tiny).attrs["status"] == "completed"  # a bar on stderr

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    stream = Terminal()
    run_scene("tumour", progress=stream, **tiny)
    text = stream.getvalue()
    assert "compiling" in text and "5/5 t = 0.01/0.01" in text and "steps/s" in text


# --- numba's compilation is out of every clock, and shown as "compiling" -----------------------------


class FakeCompiler:
    """Numba's compiler lock as a CompileWatch sees it, on fake clocks: ``compile(seconds)``."""

    def __init__(self, clock: FakeClock):
        self.clock = clock

    def compile(self, watch, seconds: float) -> None:
        watch.on_start(None)
        watch.on_start(None)  # a callee compiled within: nested, counted once
        self.clock.t += seconds
        watch.on_end(None)
        watch.on_end(None)


def test_run_clock_leaves_compilation_out_of_elapsed_the_budget_and_the_progress():
    from angio_sweep.model.compile_watch import CompileWatch
    from angio_sweep.sweep.compute import RunClock

    clock = FakeClock(100.0)
    compiler = FakeCompiler(clock)
    reports = []
    watch = CompileWatch(wall=clock, cpu=clock, announce_after=0)
    run_clock = RunClock(3, budget=5.0, forward=lambda *r: reports.append(r), watch=watch)
    watch.on_start_callback = run_clock._compiling
    run_clock(0, 3)  # step 0 at t = 100
    compiler.compile(watch, 13.0)  # the lazy compilation of the step kernels: 13 s
    clock.t += 1.0
    run_clock(1, 3)
    clock.t += 1.0
    run_clock(2, 3)
    compiler.compile(watch, 30.0)  # a kernel's threaded copy, later in the run: not past the 5 s budget
    clock.t += 1.0
    run_clock(3, 3)
    assert list(run_clock.elapsed([0, 1, 2, 3])) == [0.0, 1.0, 2.0, 3.0]
    assert list(run_clock.elapsed_cpu([0, 1, 2, 3])) == [0.0, 1.0, 2.0, 3.0]
    assert watch.seconds() == 43.0 and watch.count == 2
    # the progress gets the compute time and, when numba starts, a "compiling" report
    assert reports == [
        (0, 3, 0.0, False),
        (0, 3, 0.0, True),
        (1, 3, 1.0, False),
        (2, 3, 2.0, False),
        (2, 3, 2.0, True),
        (3, 3, 3.0, False),
    ]


def test_compile_watch_sees_numba_compile_a_function():
    import numba

    from angio_sweep.model.compile_watch import CompileWatch

    @numba.njit(cache=False)
    def fresh(x):
        return x + 1

    started = []
    with CompileWatch(on_start=lambda: started.append(1), announce_after=0) as watch:
        assert fresh(1) == 2
    assert watch.count == 1 and started == [1] and watch.seconds() > 0 and not watch.compiling
    assert fresh(2.5) == 3.5 and watch.count == 1  # uninstalled: not seen


def test_the_eta_of_a_run_does_not_count_its_compilation():
    # step 1 came after 13 s of compiling: the run's own clock says 0.01 s of compute; the display's clock 13 s
    clock = FakeClock(0.0)
    stream = io.StringIO()
    progress = Progress(stream, total=1, every=10.0, clock=clock)
    progress.started("r", "", n_steps=15000, dt=0.002)
    progress.run_progress("r", 0, 15000, seconds=0.0)
    progress.run_progress("r", 0, 15000, seconds=0.0, compiling=True)
    assert progress.running["r"].text(clock.t).endswith("t = 0/30, compiling")
    clock.t = 13.01
    progress.run_progress("r", 1, 15000, seconds=0.01)
    state = progress.running["r"]
    assert state.rate() == pytest.approx(100.0) and state.remaining(clock.t) == pytest.approx(149.99)
    assert "ETA 2m30s" in state.text(clock.t)


def test_live_bars_say_compiling_while_numba_compiles_and_read_cleanly():
    clock = FakeClock(0.0)
    stream = io.StringIO()
    progress = Progress(stream, total=1, clock=clock, live=True, name="one")
    progress.started("abcdef0123456789", "mu=10", n_steps=100, dt=0.1)
    progress.run_progress("abcdef0123456789", 0, 100, seconds=0.0)
    progress.run_progress("abcdef0123456789", 0, 100, seconds=0.0, compiling=True)
    assert stream.getvalue().rstrip("\x1b[A").endswith("0/100 t = 0/10, compiling")
    clock.t = 20.0
    progress.run_progress("abcdef0123456789", 50, 100, seconds=5.0)
    assert "50/100 t = 5/10 [00:05<00:05, 10 steps/s]" in stream.getvalue()
    progress.close()
    text = stream.getvalue()
    assert "one: 0/1 run |" in text and "| done 0, failed 0, in flight 1, ETA 5s" in text
    assert "|, " not in text and "runs" not in text  # no comma after a bar; one run is "1 run"


def test_bars_on_a_terminal_of_0_columns_get_a_width_whatever_columns_says(monkeypatch):
    import os
    import pty

    from angio_sweep.sweep.progress import _width

    monkeypatch.setenv("COLUMNS", "80")
    master, slave = pty.openpty()  # a new pty is 0 x 0
    try:
        with os.fdopen(slave, "w", closefd=False) as stream:
            assert _width(stream) == {"ncols": 100, "nrows": 40}
    finally:
        os.close(master)
        os.close(slave)
