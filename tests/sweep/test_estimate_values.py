"""The cost model's arithmetic, on made-up probes: the move from the clustered start's cost to the spread
state's (the mean of min(1, sqrt(t / T)) over the run), and the upper figure that follows the support of H
from a probe that saw little or none."""

from __future__ import annotations

import math

import numpy as np
import pytest

from angio_sweep.api import resolve_scene
from angio_sweep.sweep import estimate as est
from angio_sweep.sweep.estimate import T_SPREAD, Probe


def test_the_spread_takes_the_paper_time():
    assert T_SPREAD == 30.0


@pytest.mark.parametrize(
    ("t_end", "mean_g"),
    [(T_SPREAD / 4, (2 / 3) * 0.5), (T_SPREAD, 2 / 3), (2 * T_SPREAD, 1 - 1 / 6), (4 * T_SPREAD, 1 - 1 / 12)],
)
def test_a_run_moves_to_the_spread_cost_by_the_mean_of_sqrt_t(t_end, mean_g):
    timed = Probe(per_step=1.0, steps=10, n_support_start=1, n_support_end=1, bound=1, spread_per_step=3.0)
    n_steps, dt = 100, t_end / 100
    assert timed.seconds(n_steps, dt) == pytest.approx((1.0 + 2.0 * mean_g) * n_steps, rel=1e-12)


def test_without_a_spread_probe_or_a_time_step_every_step_costs_the_probes():
    timed = Probe(per_step=2.0, steps=10, n_support_start=1, n_support_end=1, bound=1)
    assert timed.seconds(50, 0.1) == 100.0
    spread = Probe(per_step=2.0, steps=10, n_support_start=1, n_support_end=1, bound=1, spread_per_step=5.0)
    assert spread.seconds(50) == 100.0
    assert spread.upper(50) == 250.0 and Probe(2.0, 1, 1, 1, 1, spread_per_step=1.0).upper(50) == 100.0


@pytest.mark.parametrize(
    ("start", "end", "steps", "bound", "expected"),
    [
        # support 1 (at least one point) -> 5 over 4 steps: 1 more point a step, [5, 6, 7] / mean(1, 5) = 18 / 3
        (0.0, 5.0, 4, 100.0, 6.0),
        # no support seen at either end: one point each, no growth: the probe's cost per step
        (0.0, 0.5, 1, 10.0, 3.0),
        # growth capped by the bound: [5, 6, 6] / 3
        (1.0, 5.0, 4, 6.0, 17 / 3),
        # a bound below the probe's end support: the end support is the cap
        (1.0, 5.0, 4, 2.0, 15 / 3),
        # growth over a one-step probe: [3, 5, 7] / mean(1, 3)
        (1.0, 3.0, 1, 100.0, 15 / 2),
        # a probe of no steps: no growth (and no division by zero)
        (1.0, 1.0, 0, 10.0, 3.0),
        # a support that shrank: no growth, never a negative one: [3, 3, 3] / mean(5, 3)
        (5.0, 3.0, 2, 100.0, 9 / 4),
    ],
)
def test_the_upper_figure_follows_the_support_from_at_least_one_point(start, end, steps, bound, expected):
    timed = Probe(per_step=1.0, steps=steps, n_support_start=start, n_support_end=end, bound=bound)
    assert timed.upper(3) == pytest.approx(expected, rel=1e-12)


def test_the_probes_defaults():
    """The timing run: 5 untimed warm-up steps, then at least 100 steps and 0.3 CPU s, at most 2000 steps."""
    assert (est.WARMUP_STEPS, est.PROBE_STEPS, est.PROBE_SECONDS, est.PROBE_MAX_STEPS) == (5, 100, 0.3, 2000)
    assert math.isnan(Probe(1.0, 1, 1, 1, 1).spread_per_step)


@pytest.mark.parametrize(("t_end", "spread"), [(2.9, False), (3.0, True)])
def test_a_run_of_a_tenth_of_the_spread_time_or_longer_is_probed_spread_too(t_end, spread):
    config = resolve_scene("tumour", time={"t_end": t_end}, output={"field_interval": 0.1, "cell_interval": 0.1})
    assert est.needs_spread_probe(config) is spread


def test_the_estimates_table_and_total():
    from angio_sweep.sweep.progress import format_duration

    assert est.Estimate().lines() == ["  cost: nothing to run"] and est.Estimate().seconds == 0
    table = est.Estimate(rows=[("a", 2, 3.0, "src"), ("b", 1, 10.0, "src2")], upper={1: 20.0})
    assert table.seconds == 16.0
    assert table.lines() == [
        f"  cost: about {format_duration(16.0)} of compute for 3 runs (divide by the number of workers)",
        f"        2 x {format_duration(3.0):>7}  a  (src)",
        f"        1 x {format_duration(10.0):>7}  b  (src2; at most {format_duration(20.0)})",
    ]
    # runs not timed count as the mean of those timed
    assert est.Estimate(per_run={"a": 2.0, "b": math.nan, "c": 4.0}).seconds == 9.0
    assert math.isnan(est.Estimate(per_run={"a": math.nan}).seconds)


@pytest.mark.parametrize(("max_probes", "timed"), [(0, False), (1, True), (None, True)])
def test_no_class_is_timed_when_more_than_max_probes_would_be(tmp_path, monkeypatch, max_probes, timed):
    from angio_sweep.sweep.plan import PlannedRun

    config = resolve_scene("tumour", time={"t_end": 0.1}, output={"field_interval": 0.05, "cell_interval": 0.05})
    calls = []
    probe = Probe(per_step=1e-3, steps=100, n_support_start=1, n_support_end=1, bound=1)
    monkeypatch.setattr(est, "_probe", lambda config: (calls.append(config), probe)[1])
    run = PlannedRun((0,), {}, config, "r0")
    estimate = est.estimate_sweep(tmp_path, [run], [run], max_probes=max_probes)
    assert bool(calls) is timed
    if timed:
        assert estimate.per_run == {"r0": pytest.approx(1e-3 * config.time.steps)}
    else:
        assert math.isnan(estimate.per_run["r0"])


def test_a_timing_run_is_timed_after_its_warm_up_until_it_has_timed_enough(monkeypatch):
    """A made-up run whose steps cost 1/16 CPU s each, with the support of H at 100 + step, recorded at
    every step: after 4 warm-up steps, the timing stops at the first step past both 10 steps and more than
    1 CPU s (step 21, not 20, where it is exactly 1 s), and the window is the steps inside it (4 .. 21)."""
    import xarray as xr

    from angio_sweep.model import compile_watch
    from angio_sweep.simulation import simulate

    config = resolve_scene("tumour", time={"t_end": 1.0}, output={"field_interval": 0.1, "cell_interval": 0.1})
    now = [0.0]
    seen = {}

    class Watch:
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def compute_cpu(self):
            return now[0]

    def run(short, progress):
        seen["short"] = short
        recorded = []
        for step in range(short.time.steps + 1):
            now[0] = step / 16
            recorded.append(step)
            try:
                progress(step, short.time.steps)
            except est._ProbeStop:
                break
        steps = np.array(recorded)
        return xr.Dataset({"n_support": ("time", 100.0 + steps)}, coords={"step": ("time", steps)})

    monkeypatch.setattr(compile_watch, "CompileWatch", Watch)
    monkeypatch.setattr(simulate, "run", run)
    timed = est.probe(config, steps=10, warmup=4, seconds=1.0, max_steps=100, spread=False)
    total = 4 + 100  # warm-up and the most steps, within the run's 500
    dt = config.time.dt
    short = seen["short"]
    assert short.time.t_end == pytest.approx(total * dt) and short.output.field_interval == pytest.approx(5 * dt)
    assert short.output.cell_interval == pytest.approx(total * dt)
    assert timed.per_step == 1 / 16
    assert (timed.steps, timed.n_support_start, timed.n_support_end) == (17, 104.0, 121.0)


def _tumour(**kw):
    return resolve_scene("tumour", time={"t_end": 0.1}, output={"field_interval": 0.05, "cell_interval": 0.05}, **kw)


def test_a_cost_class_tells_m_0_from_any_other_m():
    """M = 0 skips the fibronectin's Cahn-Hilliard part: its own class; M = 1 and M = 2 cost the same."""
    zero, one, two = (est.cost_class(_tumour(params={"M": m})) for m in (0.0, 1.0, 2.0))
    assert zero != two and one == two


def test_every_class_left_untimed_is_listed(tmp_path):
    from angio_sweep.sweep.plan import PlannedRun

    runs = [PlannedRun((i,), {}, _tumour(grid={"shape": [n, n]}), f"r{i}") for i, n in enumerate((16, 24))]
    estimate = est.estimate_sweep(tmp_path, runs, runs, probe=False)
    assert [row[1] for row in estimate.rows] == [1, 1] and set(estimate.per_run) == {"r0", "r1"}
    assert all(row[3] == "no earlier runs; timing skipped" for row in estimate.rows)


@pytest.mark.parametrize("spread", [math.nan, 2e-3])
def test_a_probe_of_the_spread_state_gives_an_upper_figure_and_says_so(tmp_path, monkeypatch, spread):
    from angio_sweep.sweep.plan import PlannedRun

    timed = Probe(per_step=1e-3, steps=100, n_support_start=1, n_support_end=1, bound=1, spread_per_step=spread)
    monkeypatch.setattr(est, "_probe", lambda config: timed)
    config = _tumour()
    run = PlannedRun((0,), {}, config, "r0")
    estimate = est.estimate_sweep(tmp_path, [run], [run])
    if math.isnan(spread):
        assert estimate.upper == {} and estimate.rows[0][3] == f"timing runs of {est.PROBE_STEPS}+ steps"
    else:
        assert estimate.upper == {0: timed.upper(config.time.steps)}
        assert estimate.rows[0][3] == f"timing runs of {est.PROBE_STEPS}+ steps, cells as drawn and spread apart"
