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
    assert "abcdef01 mu=10" in text and "t = 5/5" in text and "step/s" in text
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
    assert "compiling" in text and "5/5, t = 0.01/0.01" in text and "step/s" in text
