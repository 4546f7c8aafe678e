"""Cost estimates against known values: the support bound in d = 1, 2, 3, the median of earlier runs, and
the probe's cost per step against the grid's size, where a step costs in proportion to the grid points."""

from __future__ import annotations

import math

import pytest
from conftest import ONE_D, three_d

from angio_sweep.api import resolve_scene
from angio_sweep.config.steppers import DEFAULT_H_TOL
from angio_sweep.sweep import estimate as est
from angio_sweep.sweep.plan import PlannedRun

THREE_D = three_d([16, 20, 10])


def _radius(config) -> float:
    return config.params.a5 * math.log(config.cells.count / DEFAULT_H_TOL)


def test_the_support_bound_in_one_and_three_dimensions():
    """Each cell's disc is the d-ball of the cut-off radius: 2 r points' worth of length in d = 1, 4/3 pi r^3
    of volume in d = 3 (anisotropic cells: 1.25 x 1 x 2), capped by the grid's points."""
    one = resolve_scene("sprouting", time={"t_end": 1.0}, **ONE_D)
    assert est.support_bound(one) == pytest.approx(min(200, 5 * 2 * _radius(one) / 0.25), rel=1e-12)
    three = resolve_scene("sprouting", time={"t_end": 1.0}, **THREE_D)
    ball = 4 / 3 * math.pi * _radius(three) ** 3
    assert est.support_bound(three) == pytest.approx(min(16 * 20 * 10, 6 * ball / (1.25 * 1.0 * 2.0)), rel=1e-12)
    many = three.model_copy(update={"cells": three.cells.model_copy(update={"count": 10**4})})
    assert est.support_bound(many) == 16 * 20 * 10


def _config(shape, t_end=1.0, **kw):
    return resolve_scene(
        "tumour",
        grid={"shape": list(shape)},
        time={"t_end": t_end},
        output={"field_interval": t_end / 5, "cell_interval": t_end / 5},
        **kw,
    )


def test_earlier_runs_give_the_median_cost_per_step(monkeypatch):
    config = _config((32, 32))
    key = est.cost_class(config)
    statuses = [
        {
            "status": "completed",
            "steps_taken": 100,
            "compute_cpu_time": s,
            "wall_time": 9.0,
            "config_json": config.model_dump_json(),
        }
        for s in (0.1, 0.4, 0.2, 3.0)
    ]
    statuses += [
        {
            "status": "failed",
            "steps_taken": 100,
            "compute_cpu_time": 99.0,
            "wall_time": 99.0,
            "config_json": config.model_dump_json(),
        },
        {
            "status": "completed",
            "steps_taken": 0,
            "compute_cpu_time": 99.0,
            "wall_time": 99.0,
            "config_json": config.model_dump_json(),
        },
        {"status": "completed", "steps_taken": 50, "wall_time": 1.0, "config_json": config.model_dump_json()},
        {"status": "completed", "steps_taken": 10, "wall_time": 1.0, "config_json": "{not json"},
        None,
    ]
    per_step = est.per_step_by_class(statuses)
    assert per_step == {key: pytest.approx([1e-3, 4e-3, 2e-3, 3e-2, 2e-2])}  # the last from its wall time
    monkeypatch.setattr(est, "_per_step_from_results", lambda folder: per_step)
    monkeypatch.setattr(est, "_probe", lambda *a, **k: pytest.fail("no timing run: earlier runs give the cost"))
    run = PlannedRun((0,), {}, config, "r0")
    estimate = est.estimate_sweep(".", [run], [run])
    # the median of five: the third smallest, 4e-3 s per step, times the run's steps
    assert estimate.per_run == {"r0": pytest.approx(4e-3 * config.time.steps)}
    assert estimate.rows[0][3] == "median of 5 earlier runs"


def test_a_probes_estimate_is_within_a_factor_2_of_the_timed_run():
    """A short run (about a second of stepping): the estimate from the probe (its first steps timed) against
    the run's own CPU time of stepping. The slow test of test_estimate.py holds longer runs to 30 %; this one
    runs with the fast tests, so that a wrong factor in the estimate (a step counted twice, a window off by
    its warm-up) cannot pass."""
    from angio_sweep.sweep.compute import compute_run

    compute_run(_config((16, 16), 0.02), {})  # compiled before either is timed
    config = _config((64, 64), 12.0)
    estimate = est.probe(config, spread=False).seconds(config.time.steps, config.time.dt)
    measured = float(compute_run(config, {})["elapsed_cpu"].values[-1])
    assert measured > 0.3, f"{measured:.2f} s is too short to compare"
    assert 0.5 < estimate / measured < 2.0, (estimate, measured)


def test_the_upper_figure_of_a_probe_that_saw_no_support():
    """Supports below one point count as one: the run's every step costs the probe's step."""
    timed = est.Probe(per_step=1e-3, steps=10, n_support_start=0.0, n_support_end=0.0, bound=0.0)
    assert timed.upper(100) == pytest.approx(0.1, rel=1e-12)
    half = est.Probe(per_step=1e-3, steps=10, n_support_start=0.5, n_support_end=0.5, bound=0.5)
    assert half.upper(100) == pytest.approx(0.1, rel=1e-12)


def test_a_probe_of_a_run_shorter_than_its_warm_up_times_its_last_step(monkeypatch):
    """A clock that reads k^2 ms at step k: the mean step over a window [first, taken] is (first + taken) ms.
    A run of 3 steps (fewer than the 5 warm-up steps) is timed over its last step only: 5 ms."""
    from angio_sweep.model.compile_watch import CompileWatch

    calls = iter(range(10**6))
    monkeypatch.setattr(CompileWatch, "compute_cpu", lambda self: next(calls) ** 2 * 1e-3)
    config = resolve_scene(
        "tumour",
        grid={"shape": [16, 16]},
        time={"t_end": 0.006},
        output={"field_interval": 0.002, "cell_interval": 0.002},
    )
    assert config.time.steps == 3
    per_step, window, _, _ = est._time_steps(config, steps=100, warmup=5, seconds=0.0, max_steps=100)
    assert per_step == pytest.approx(5e-3, rel=1e-9)
    assert window >= 1
