"""``analysis.goals`` and ``angio-sweep goals`` on crafted work-precision tables with known errors, and the two
measurements the goals rest on: the interpolant's order and the reference's own spatial error."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from angio_sweep.analysis import goals
from angio_sweep.analysis.errors import common_grid
from angio_sweep.analysis.workprecision import FORMAT, reference_error, write_table
from angio_sweep.cli.main import main

MEASURES = ("field_max", "field_l2_degraded", "vessel_area", "cells_rms")
FOURTH = {"name": "semi-implicit", "space_order": 4}
SECOND_IN_TIME = {"name": "semi-implicit", "space_order": 4, "time_order": 2}


def _table(rows, *, mu=10.0, reference_grid=768, times=(10.0, 30.0), name="space"):
    """A table of ``rows``: dicts with role, stepper, grid, dt, cost (to the last time) and errors per measure
    (a value for every time)."""
    n_ref = reference_grid**2
    data = {
        "role": [r["role"] for r in rows],
        "method": [r.get("method", r["role"]) for r in rows],
        "stepper_json": [json.dumps(r.get("stepper", FOURTH), sort_keys=True) for r in rows],
        "grid": [f"{r['grid']}x{r['grid']}" for r in rows],
        "points": [r["grid"] ** 2 for r in rows],
        "dx": [50.0 / r["grid"] for r in rows],
        "dt": [r["dt"] for r in rows],
        "status": ["completed"] * len(rows),
    }
    ds = xr.Dataset({k: ("row", np.array(v)) for k, v in data.items()}, coords={"time": list(times)})
    ds["compute_time"] = (("row", "time"), np.array([[r.get("cost", 1.0)] * len(times) for r in rows]))
    for m in MEASURES:
        ds[m] = (("row", "time"), np.array([r.get(m, [0.0] * len(times)) for r in rows], float))
    ds.attrs.update(
        format=FORMAT,
        study=name,
        scene="tumour",
        params_json=json.dumps({"M": 1.0, "mu": mu, "noise": 0.0}),
        reference_points=n_ref,
        vessel_threshold=0.9,
        t_end=times[-1],
    )
    return ds


def _errors(n_times=2, **values):
    return {m: [values.get(m, 0.0)] * n_times for m in MEASURES}


def _space_table(stepper_256=FOURTH):
    return _table(
        [
            {"role": "reference", "grid": 768, "dt": 0.002},
            {
                "role": "method",
                "method": "fourth order",
                "grid": 256,
                "dt": 0.002,
                "cost": 12.0,
                "stepper": stepper_256,
                **_errors(field_max=3e-3, field_l2_degraded=5e-4, vessel_area=0.01, cells_rms=0.005),
            },
            {
                "role": "method",
                "method": "fourth order",
                "grid": 384,
                "dt": 0.002,
                "cost": 40.0,
                **_errors(field_max=1e-3, field_l2_degraded=2e-4, vessel_area=0.005, cells_rms=0.001),
            },
        ]
    )


def _time_table(extra=()):
    return _table(
        [
            {"role": "reference", "grid": 256, "dt": 0.00025, "stepper": SECOND_IN_TIME},
            {
                "role": "reference-dt-check",
                "grid": 256,
                "dt": 0.0005,
                "stepper": SECOND_IN_TIME,
                **_errors(field_max=1e-4),
            },
            {
                "role": "method",
                "method": "first order in time",
                "grid": 256,
                "dt": 0.002,
                "cost": 12.0,
                **_errors(field_max=2.5e-3, cells_rms=0.004),
            },
            *extra,
        ],
        reference_grid=256,
        name="time",
    )


def test_a_run_meets_a_goal_when_space_time_and_own_errors_add_up_within_the_bound():
    verdicts = goals.judge_all([_space_table(), _time_table()])
    fmax = next(v for v in verdicts if v.measure == "field_max" and v.time == 10.0)
    # 256^2: space 3e-3 + time 2.5e-3 + the time reference's own 1e-4 = 5.6e-3 > 5e-3; 384^2 (the same stepper
    # and dt, so the same time error): 1e-3 + 2.6e-3 = 3.6e-3 meets it, but costs 40 s > 15 s
    assert fmax.status == "missed in cost"
    assert fmax.best.label == "fourth order, 384x384, dt 0.002"
    assert fmax.best.total == pytest.approx(1e-3 + 2.5e-3 + 1e-4)
    cells = next(v for v in verdicts if v.measure == "cells_rms" and v.time == 10.0)
    assert cells.status == "met" and cells.best.total == pytest.approx(0.005 + 0.004)
    area = next(v for v in verdicts if v.measure == "vessel_area" and v.time == 30.0)
    assert area.status == "met" and area.best.total == pytest.approx(0.01)
    assert area.best.cost == pytest.approx(12.0)


def test_the_time_error_is_added_only_for_the_same_stepper_and_dt():
    space = _space_table(stepper_256=SECOND_IN_TIME)
    verdicts = goals.judge_all([space, _time_table()])
    fmax = next(v for v in verdicts if v.measure == "field_max" and v.time == 10.0)
    assert fmax.status == "met"  # no time table holds time_order 2 at dt 0.002: its time error is not measured
    assert not np.isfinite(fmax.best.time)


def test_a_shorter_study_has_its_cost_scaled_to_t_30():
    short = _table(
        [
            {"role": "reference", "grid": 768, "dt": 0.002},
            {"role": "method", "grid": 256, "dt": 0.002, "cost": 6.0, **_errors(1, vessel_area=0.01)},
        ],
        times=(10.0,),
    )
    area, later = [v for v in goals.judge_all([short]) if v.measure == "vessel_area"]
    assert later.time == 30.0 and later.status == "not measured"
    assert area.best.cost == pytest.approx(18.0)
    assert area.status == "missed in cost"  # 18 s > 15 s


def test_the_cli_prints_each_goal_and_exits_1_when_one_is_missed(tmp_path, capsys):
    for name, table in (("space", _space_table()), ("time", _time_table())):
        write_table(table, tmp_path / name / "analysis")
    (tmp_path / "empty").mkdir()
    code = main(["goals", str(tmp_path / "space"), str(tmp_path / "time"), str(tmp_path / "empty")])
    out = capsys.readouterr().out
    assert code == 1
    assert "skipped: " in out and "empty" in out
    assert "mu = 10, t = 10, f, max norm <= 0.005 in <= 15 s: MISSED IN COST" in out
    assert "mu = 10, t = 30, vessel area (f < 0.9), relative <= 0.02 in <= 15 s: MET" in out
    assert "mu = 10, every goal at once: no single run measured meets them all" in out


def test_the_cli_exits_2_without_a_table(tmp_path, capsys):
    assert main(["goals", str(tmp_path)]) == 2
    assert "no work-precision table" in capsys.readouterr().err


# --- what the goals rest on: the interpolant's order and the reference's own spatial error ------------


def test_the_reference_is_interpolated_onto_a_coarser_grid_at_fourth_order():
    def on(n):
        x = (np.arange(n) + 0.5) / n
        f = np.cos(3 * x)[:, None] * np.sin(2 * x + 0.3)[None, :]
        return xr.DataArray(f, dims=("x", "y"), coords={"x": x, "y": x})

    errors = []
    for n in (32, 64, 128):
        coarse, fine = common_grid(on(2 * n), on(3 * n))  # ratio 1.5: no coarse centre is a fine one
        errors.append(float(np.abs(coarse - fine).max()))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.7), orders


@pytest.mark.parametrize("observed", [5.0, 2.0])
def test_the_references_spatial_error_uses_the_lower_of_its_schemes_and_the_observed_order(observed):
    # errors against the 768^2 reference of the 512^2 grid check and a 384^2 run: C (dx^p - dx_ref^p); a fourth-order
    # scheme: an observed 5 is capped at 4, an observed 2 (grids not yet asymptotic) taken as it is (larger estimate)
    a, b = 768 / 384, 768 / 512
    check = 1e-4
    rows = [
        {"role": "reference", "grid": 768, "dt": 0.002},
        {"role": "reference-grid-check", "grid": 512, "dt": 0.002, "field_max": [check] * 2},
        {
            "role": "grid-reference",
            "grid": 384,
            "dt": 0.002,
            "field_max": [check * (a**observed - 1) / (b**observed - 1)] * 2,
        },
    ]
    table = _table(rows)
    own, text = reference_error(table, "field_max", 10.0)
    assert own == pytest.approx(check / (b ** min(observed, 4.0) - 1), rel=1e-6)
    assert ("observed order in space (2) is below the scheme's (4)" in text) == (observed == 2.0)


# --- costs from a benchmark (angio-sweep bench --goal-costs --json) -------------------------------------------


def _costs_file(path, runs, *, mu=10.0, t_end=30.0):
    base = {"grid": 256, "order": 2, "time_order": 1, "dt": 0.002, "wall": 8.0, "status": "completed"}
    data = {"format": goals.COSTS_FORMAT, "mu": mu, "t_end": t_end, "baseline": base, "runs": runs}
    path.write_text(json.dumps(data))
    return path


def _row(grid, wall, *, order=4, time_order=1, dt=0.002, **levers):
    return {
        "grid": grid,
        "order": order,
        "time_order": time_order,
        "dt": dt,
        "wall": wall,
        "status": "completed",
        "ratio_to_baseline": wall / 8.0,
        **levers,
    }


def test_a_costs_file_replaces_the_study_times_of_the_runs_it_timed(tmp_path):
    # the study says 40 s for 384^2 (taken under load); the benchmark timed it at 14 s, and 256^2 not at all
    costs = goals.read_costs(_costs_file(tmp_path / "c.json", [_row(384, 14.0)]))
    verdicts = goals.judge_all([_space_table(), _time_table()])
    goals.apply_costs(verdicts, costs)
    fmax = next(v for v in verdicts if v.measure == "field_max" and v.time == 10.0)
    assert fmax.status == "met" and fmax.best.label == "fourth order, 384x384, dt 0.002"
    assert fmax.best.cost == pytest.approx(14.0) and fmax.best.cost_source.startswith("benchmark c.json")
    area = next(v for v in verdicts if v.measure == "vessel_area" and v.time == 10.0)
    assert area.best.label.startswith("fourth order, 256x256") and area.best.cost == pytest.approx(12.0)
    assert area.best.cost_source == "study compute time, not benchmarked"


def test_the_cheapest_setting_of_a_timed_run_counts_and_is_named(tmp_path):
    rows = [_row(384, 20.0), _row(384, 11.0, preconditioner="multigrid", threads=2), _row(384, 5.0, dt=0.004)]
    costs = goals.read_costs(_costs_file(tmp_path / "c.json", rows, t_end=10.0))
    wall, source = costs[goals.cost_key(10.0, 4, 1, "384x384", 0.002)]
    assert wall == pytest.approx(33.0)  # 11 s to t = 10, scaled to the goal's t = 30
    assert "preconditioner multigrid, threads 2" in source and "scaled from t = 10" in source


def test_a_grid_is_judged_at_another_time_order_once_a_benchmark_timed_it(tmp_path):
    # the time table holds time_order 2 at dt 0.002 (time error 1e-3 in f max); no study ran 256^2 with it
    second = {"role": "method", "method": "second order in time", "grid": 256, "dt": 0.002, "cost": 12.0}
    time = _time_table(extra=[{**second, "stepper": SECOND_IN_TIME, **_errors(field_max=1e-3)}])
    untimed = goals.judge_all([_space_table(), time])
    fmax = next(v for v in untimed if v.measure == "field_max" and v.time == 10.0)
    assert fmax.status == "missed in cost"  # the composite is not judged before it is timed
    verdicts = goals.judge_all([_space_table(), time])
    goals.apply_costs(verdicts, goals.read_costs(_costs_file(tmp_path / "c.json", [_row(256, 13.0, time_order=2)])))
    fmax = next(v for v in verdicts if v.measure == "field_max" and v.time == 10.0)
    assert fmax.status == "met" and fmax.best.label == "fourth order, 256x256, dt 0.002, time_order 2"
    assert fmax.best.total == pytest.approx(3e-3 + 1e-3 + 1e-4)  # space + time_order 2's time + its reference's own


def test_the_cli_names_where_each_cost_came_from_and_refuses_a_bad_costs_file(tmp_path, capsys):
    for name, table in (("space", _space_table()), ("time", _time_table())):
        write_table(table, tmp_path / name / "analysis")
    folders = [str(tmp_path / "space"), str(tmp_path / "time")]
    path = _costs_file(tmp_path / "costs.json", [_row(384, 14.0)])
    assert main(["goals", *folders, "--costs", str(path)]) == 0  # every goal met once 384^2 costs 14 s
    out = capsys.readouterr().out
    assert "mu = 10, t = 10, f, max norm <= 0.005 in <= 15 s: MET" in out
    assert "14 s (benchmark costs.json, 1.75x its baseline)" in out
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "something else"}))
    assert main(["goals", *folders, "--costs", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.json" in err and "'format'" in err


def test_the_chart_draws_a_figure_per_case_and_time_and_every_run_lists_each_run(tmp_path, capsys):
    for name, table in (("space", _space_table()), ("time", _time_table())):
        write_table(table, tmp_path / name / "analysis")
    folders = [str(tmp_path / "space"), str(tmp_path / "time")]
    main(["goals", *folders, "--every-run", "--chart", str(tmp_path / "charts")])
    out = capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "charts").iterdir()) == ["goals-mu10-t10.png", "goals-mu10-t30.png"]
    assert "      run: fourth order, 256x256, dt 0.002: 0.0056 = space 0.003" in out
