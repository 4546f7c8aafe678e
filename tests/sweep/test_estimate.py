"""The cost estimate against finished runs, and the choice of serial or dask from it."""

from __future__ import annotations

import pytest

from angio_sweep.api import resolve_scene
from angio_sweep.sweep.backends import CLUSTER_STARTUP, auto_mode
from angio_sweep.sweep.compute import compute_run
from angio_sweep.sweep.estimate import Probe, probe, support_bound


def _config(shape, t_end, M):
    return resolve_scene(
        "tumour",
        grid={"shape": list(shape)},
        time={"t_end": t_end},
        params={"M": M},
        output={"field_interval": t_end / 5, "cell_interval": t_end / 5},
    )


# runs of >= 1 s of stepping each (tiny runs are noisy), PDE and ODE, three grids; sized for a fast core
# (1.6-2.7 s of CPU each on a core 2.5x faster than the first one, where the first sizes ran 0.3-0.5 s)
CASES = [((96, 96), 30.0, 1.0), ((256, 256), 15.0, 0.0), ((128, 128), 30.0, 1.0)]


@pytest.mark.slow
def test_the_estimate_is_within_30_percent_of_finished_runs():
    # compile once here: the probe of the first case would otherwise be this process's first run (both skip
    # compilation anyway: the probe its warm-up steps, the measure below the set-up before step 0)
    compute_run(_config((24, 24), 0.05, 1.0), {})
    report = []
    for shape, t_end, M in CASES:
        config = _config(shape, t_end, M)
        # a second attempt (new probe, new run) if the first misses: on this shared 2-core machine the CPU
        # time of one configuration varied 1.6-2.3 s between two runs; an estimator off by more than 30 %
        # misses twice
        for attempt in (1, 2):
            estimate = probe(config).seconds(config.time.steps, config.time.dt)
            ds = compute_run(config, {})
            # compute: step 0 to the last step, no set-up; CPU time, as the probe's (the load of other
            # processes swings wall time 2-5x here, so wall times would test the machine, not the estimate)
            measured = float(ds["elapsed_cpu"].values[-1])
            assert measured >= 1.0, f"{shape}: {measured:.2f} s is too short to compare"
            report.append(
                f"{shape} M={M} (attempt {attempt}): estimate {estimate:.2f} s, measured "
                f"{measured:.2f} s CPU ({float(ds['elapsed'].values[-1]):.2f} s wall)"
            )
            print(report[-1])
            if abs(estimate / measured - 1) <= 0.30:
                break
        assert abs(estimate / measured - 1) <= 0.30, "; ".join(report)


def test_a_probe_skips_the_warm_up_and_reads_the_support():
    config = _config((24, 24), 0.4, 1.0)
    timed = probe(config, steps=40, warmup=10, seconds=0.0, spread=False)  # 200 steps: the first 50 timed
    assert 40 <= timed.steps <= 50 and timed.per_step > 0
    assert 0 < timed.n_support_start <= timed.n_support_end <= 24 * 24
    assert timed.n_support_end <= timed.bound <= 24 * 24


def test_the_upper_figure_follows_the_support_up_to_its_bound():
    timed = Probe(per_step=1e-3, steps=100, n_support_start=900, n_support_end=1100, bound=2000)
    assert timed.seconds(1000) == pytest.approx(1.0)
    # support 1100 + 2 per step, capped at 2000 after 450 steps; the probe's steps belong to support 1000
    expected = sum(min(1100 + 2 * k, 2000) for k in range(1000)) * 1e-3 / 1000
    assert timed.upper(1000) == pytest.approx(expected)
    assert timed.upper(1000) > timed.seconds(1000)


def test_support_bound_is_the_cells_discs_apart_capped_by_the_grid():
    import math

    from angio_sweep.config.steppers import DEFAULT_H_TOL

    config = _config((16, 16), 0.1, 1.0)  # the tumour domain: 50 x 50, 20 cells
    radius = config.params.a5 * math.log(20 / DEFAULT_H_TOL)  # h_cutoff_radius with the default h_tol
    assert support_bound(config) == pytest.approx(20 * math.pi * radius**2 / (50 / 16) ** 2)
    assert support_bound(_config((1024, 1024), 0.1, 1.0)) < 1024**2
    assert support_bound(config.model_copy(update={"cells": config.cells.model_copy(update={"count": 10**4})})) == 256


def test_auto_mode_picks_serial_below_the_cluster_start_up():
    # 12 runs at 64^2 took 1.19 s serially and 6.11 s on dask: serial
    assert auto_mode(12, 2, 1.19)[0] == "serial"
    assert auto_mode(54, 2, 54 * 10.0)[0] == "local"
    n = 4
    threshold = CLUSTER_STARTUP * n / (n - 1)
    assert auto_mode(10, n, threshold * 0.99)[0] == "serial" and auto_mode(10, n, threshold * 1.01)[0] == "local"
    assert auto_mode(1, 4, 1e6)[0] == "serial" and auto_mode(5, 1, 1e6)[0] == "serial"
    assert auto_mode(5, 4, None) == ("local", "no cost estimate")


def test_the_estimate_moves_to_the_spread_cost_like_sqrt_t():
    timed = Probe(
        per_step=1e-3,
        steps=100,
        n_support_start=100,
        n_support_end=100,
        bound=500,
        spread_per_step=3e-3,
        spread_support=480,
    )
    assert timed.seconds(1000) == pytest.approx(1.0)  # no dt: the probe's cost per step
    # t_end = 30 = T_SPREAD: mean of sqrt(t / 30) over [0, 30] = 2/3
    assert timed.seconds(15000, 0.002) == pytest.approx(15000 * (1e-3 + 2e-3 * 2 / 3))
    # t_end = 120: sqrt up to 30, then 1: mean 1 - 30 / (3 * 120)
    assert timed.seconds(60000, 0.002) == pytest.approx(60000 * (1e-3 + 2e-3 * (1 - 30 / 360)))
    assert timed.upper(1000) == pytest.approx(3.0)


def test_spread_config_places_the_cells_apart_inside_the_domain():
    import numpy as np

    from angio_sweep.sweep.estimate import spread_config

    config = _config((32, 32), 0.1, 1.0)
    spread = spread_config(config)
    x = np.array(spread.cells.positions)
    assert x.shape == (20, 2) and spread.cells.count == 20
    (x0, x1), (y0, y1) = config.grid.domain
    assert (x[:, 0] > x0).all() and (x[:, 0] < x1).all() and (x[:, 1] > y0).all() and (x[:, 1] < y1).all()
    gaps = np.linalg.norm(x[:, None] - x[None], axis=-1)[~np.eye(20, dtype=bool)]
    assert gaps.min() == pytest.approx(10.0)  # a 5 x 5 lattice over 50 x 50
    assert spread.grid == config.grid and spread.params == config.params


def test_each_point_of_a_study_is_its_own_cost_class():
    """A study's points differ in grid, dt, substeps, method and backend: each is timed as itself."""
    from angio_sweep.sweep.estimate import class_text, cost_class

    base = _config((64, 64), 1.0, 1.0)
    euler = resolve_scene(
        "tumour",
        grid={"shape": [64, 64]},
        time={"t_end": 1.0},
        stepper={"name": "pypde", "solver": "euler", "backend": "numpy"},
        output={"field_interval": 0.2, "cell_interval": 0.2},
    )
    variants = [
        base,
        base.model_copy(update={"time": base.time.model_copy(update={"dt": 0.001})}),
        euler,
        euler.model_copy(update={"stepper": euler.stepper.model_copy(update={"substeps": 2})}),
        euler.model_copy(update={"stepper": euler.stepper.model_copy(update={"backend": "numba"})}),
        euler.model_copy(update={"stepper": euler.stepper.model_copy(update={"solver": "crank-nicolson"})}),
        _config((128, 128), 1.0, 1.0),
        _config((64, 64), 1.0, 0.0),
    ]
    assert len({cost_class(c) for c in variants}) == len(variants)
    assert cost_class(base) == cost_class(_config((64, 64), 2.0, 1.0))  # t_end is the steps, not the class
    assert (
        class_text(cost_class(variants[3]))
        == "pypde euler (backend numpy, substeps 2), 64 x 64 grid, dt 0.002, 20 cells"
    )


def test_estimates_are_per_run_and_the_probes_leave_compilation_out(monkeypatch):
    from angio_sweep.sweep import estimate as est
    from angio_sweep.sweep.plan import PlannedRun

    timed = []

    def fake_probe(config, **kw):
        timed.append(config)
        return Probe(per_step=1e-3 * config.grid.shape[0] / 64, steps=100, n_support_start=1, n_support_end=1, bound=1)

    monkeypatch.setattr(est, "_probe", fake_probe)
    runs = [
        PlannedRun((i,), {}, c, f"r{i}")
        for i, c in enumerate([_config((64, 64), 1.0, 1.0), _config((64, 64), 2.0, 1.0), _config((128, 128), 1.0, 1.0)])
    ]
    estimate = est.estimate_sweep("/nonexistent", runs, runs)
    assert len(timed) == 2  # two classes: 64 x 64 (two runs of other lengths) and 128 x 128
    assert estimate.per_run == pytest.approx({"r0": 0.5, "r1": 1.0, "r2": 1.0})  # steps x the class's cost
    assert estimate.seconds == pytest.approx(2.5)
    # past the timing budget the classes left are not timed; the total counts them at the mean of the others
    timed.clear()
    partial = est.estimate_sweep("/nonexistent", runs, runs, probe_budget=0.0)
    assert timed == [] and partial.rows[0][3].endswith("(timing budget spent)")


def test_the_sweep_eta_weighs_each_run_by_its_estimate(experiment_file, tmp_path, monkeypatch):
    """Mode auto: the estimate of each run (not steps x grid points) is the ETA's weight of it."""
    from angio_sweep.sweep import estimate as est
    from angio_sweep.sweep.experiment import load_experiment
    from angio_sweep.sweep.progress import Progress
    from angio_sweep.sweep.runner import SweepOptions, run_sweep

    path = experiment_file(name="two", replicates=2)
    experiment = load_experiment(path)
    ids = [r.run_id for r in experiment.sweep.unique_runs]
    fake = est.Estimate(per_run={ids[0]: 3.0, ids[1]: 7.0})
    monkeypatch.setattr(est, "estimate_sweep", lambda *a, **k: fake)
    weights = []
    monkeypatch.setattr(Progress, "expect", lambda self, costs: weights.append(dict(costs)))
    run_sweep(experiment, SweepOptions(out_dir=tmp_path / "out", mode="auto", quiet=True))
    assert weights == [{ids[0]: 3.0, ids[1]: 7.0}]
