"""Studies: study files, error measures, work-precision runs and charts, stability maps, suggest.

The numerical claims checked here: the semi-implicit stepper's fitted order in
dt on a work-precision study is 1 +- 0.25; py-pde's explicit Euler (one field
step per cell step) fails on a stability map where dt is far beyond its limit
(explicit_h_limit) and stays bounded below it, while the semi-implicit stepper
stays bounded everywhere on the map.
"""

from __future__ import annotations

import json
import math
import os
import textwrap

import numpy as np
import pytest
import xarray as xr
from matplotlib.lines import Line2D

from angio_sweep.analysis.errors import (
    cells_rms,
    common_grid,
    field_errors,
    measure_text,
    run_errors,
    vessel_area_error,
)
from angio_sweep.analysis.stability import outcome
from angio_sweep.analysis.stability import read_table as read_stability
from angio_sweep.analysis.workprecision import (
    FORMAT,
    evidence_text,
    fit_order,
    pareto_front,
    read_table,
    reference_error,
    rows_where,
    suggest,
    time_at_error,
    total_error_text,
    value_at,
)
from angio_sweep.cli.main import main as cli_main
from angio_sweep.cli.suggest import suggest_main
from angio_sweep.config.errors import ConfigError
from angio_sweep.config.steppers import explicit_dt_limit
from angio_sweep.model.settings import explicit_h_limit
from angio_sweep.plotting import studies as charts
from angio_sweep.sweep.compute import BudgetExceeded, RunClock
from angio_sweep.sweep.experiment import load_experiment

EXPERIMENTS = os.path.join(os.path.dirname(__file__), "..", "..", "experiments")


def load_study(path):
    """The study of an experiment file (the one loader: sweep.experiment)."""
    return load_experiment(path).study


def study_main(argv) -> int:
    """``angio-sweep study ...``: the runner's command for study files."""
    return cli_main(["study", *argv])


def _write(tmp_path, text: str, name: str = "study.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


# --- study files ------------------------------------------------------------------------------

VALID = """
[experiment]
name = "s"
scene = "tumour"

[study]
kind = "work-precision"
times = [0.2, 0.4]

[params]
noise = 0.0

[time]
t_end = 0.4

[study.reference]
dt = 0.000125
grid = 128

[[study.method]]
label = "semi-implicit"
stepper = { name = "semi-implicit" }
dt = [0.004, 0.002]
grid = [64]
"""


def test_valid_study_file_expands_into_validated_runs(tmp_path):
    study = load_study(_write(tmp_path, VALID))
    roles = [r.role for r in study.runs]
    assert roles[:3] == ["reference", "reference-dt-check", "reference-grid-check"]
    assert roles.count("method") == 2
    # the grid check (dt_ref on 64) is also the same-grid reference of the method grid: one run file
    grid_ref = [r for r in study.runs if r.role == "grid-reference"][0]
    check = [r for r in study.runs if r.role == "reference-grid-check"][0]
    assert grid_ref.run_id == check.run_id and grid_ref.shape == (64, 64)
    assert all(r.config.params.noise == 0 for r in study.runs)
    assert study.noise_text.startswith("noise off")
    assert all(r.config.output.field_interval == pytest.approx(0.2) for r in study.runs)


def test_check_time_false_plans_no_dt_check_of_the_reference(tmp_path):
    study = load_study(_write(tmp_path, VALID.replace("grid = 128", "grid = 128\ncheck_time = false", 1)))
    roles = [r.role for r in study.runs]
    assert "reference-dt-check" not in roles
    assert roles[:2] == ["reference", "reference-grid-check"]


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        (
            "grid = 128",
            "grid = 128\ncheck_time = false\ncheck_dt = 0.0005",
            "'study.reference': check_dt is given but check_time = false: expected one or the other",
        ),
        (
            'kind = "work-precision"',
            'kind = "work precision"',
            "'study.kind': expected 'work-precision' or 'stability'",
        ),
        ('scene = "tumour"', 'scene = "tumor"', "'experiment.scene': unknown scene 'tumor'"),
        ("dt = [0.004, 0.002]", "dts = [0.004, 0.002]", "unknown key 'study.method[0].dts' (did you mean 'dt'?)"),
        ("dt = [0.004, 0.002]", "dt = [0.004, -0.002]", "'study.method[0].dt': expected finite values > 0"),
        ("dt = [0.004, 0.002]", 'dt = [0.004, "a"]', "'study.method[0].dt[1]': expected a number, got 'a'"),
        ("grid = [64]", "grid = [64.0]", "'study.method[0].grid': expected grids as integers >= 4"),
        ("grid = [64]", "grid = [[64, 64, 64]]", "'study.method[0].grid': expected 2 entries per grid"),
        ("[study.reference]", "[study.refrence]", "unknown key 'study.refrence' (did you mean 'reference'?)"),
        (
            "dt = 0.000125",
            "dt = 0.004",
            "'study.reference.dt': expected a dt finer than every method dt (finest: 0.002)",
        ),
        ("grid = 128", "grid = 32", "'study.reference.grid': expected a grid at least as fine as every method grid"),
        ("[time]", "[grid]\nshape = [64, 64]\n[time]", "'grid.shape': a study varies the grid"),
        ("t_end = 0.4", "t_end = 0.4\ndt = 0.002", "'time.dt': a study varies dt"),
        (
            "noise = 0.0",
            "mu = -1.0",
            "study.method[0] 'semi-implicit' at dt = 0.004, grid [64, 64]: 'params.mu': expected",
        ),
        ("times = [0.2, 0.4]", "times = [0.2, 0.5]", "'study.times': expected times <= time.t_end = 0.4"),
        (
            'stepper = { name = "semi-implicit" }',
            'stepper = { name = "semi-implicit" }\nsubsteps = 3',
            "'study.method[0].substeps': applies to py-pde steppers",
        ),
        (
            'stepper = { name = "semi-implicit" }',
            'stepper = { name = "pypde", solver = "scipy" }\nsubsteps = "stable"',
            '"stable" applies to fixed-step solvers with a dt limit',
        ),
        (
            'stepper = { name = "semi-implicit" }\ndt = [0.004, 0.002]\ngrid = [64]',
            'stepper = { name = "pypde", solver = "euler" }\ndt = [0.004, 0.002]\ngrid = [128]',
            "'stepper.substeps': expected a field dt = time.dt / substeps within the stability limit",
        ),
        (
            "noise = 0.0",
            'noise = 1.0\n[noise]\nkind = "ou"\ndt_path = 0.0005',
            "dt = 0.000125 must be a whole multiple of noise.dt_path = 0.0005",
        ),
        ("[study]", "[study]\nsteps = 10", "'study.steps' belongs to a stability study"),
        ("[study]", "[study]\nvessel_threshold = 1.5", "'study.vessel_threshold': expected a value < 1.0, got 1.5"),
    ],
)
def test_malformed_study_files_are_rejected_naming_file_and_key(tmp_path, old, new, expected):
    assert old in VALID
    path = _write(tmp_path, VALID.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_study(path)
    message = str(err.value)
    assert message.startswith(str(path)), message
    assert expected in message, message


def test_missing_reference_syntax_errors_and_missing_files(tmp_path):
    no_ref = VALID[: VALID.index("[study.reference]")] + VALID[VALID.index("[[study.method]]") :]
    with pytest.raises(ConfigError, match=r"missing section \[study.reference\]"):
        load_study(_write(tmp_path, no_ref))
    with pytest.raises(ConfigError, match="TOML syntax error") as err:
        load_study(_write(tmp_path, VALID.replace('label = "semi-implicit"', 'label = "semi-implicit'), "bad.toml"))
    assert 'label = "semi-implicit' in str(err.value) and "line 21" in str(err.value)  # the offending line, quoted
    with pytest.raises(ConfigError, match="experiment file not found"):
        load_study(tmp_path / "absent.toml")
    twice = (
        VALID + '[[study.method]]\nlabel = "semi-implicit"\nstepper = { name = "pypde" }\ndt = [0.002]\ngrid = [16]\n'
    )
    with pytest.raises(ConfigError, match="used by another method with a different stepper"):
        load_study(_write(tmp_path, twice, "twice.toml"))


def test_shipped_study_files_load():
    for name in (
        "wp-quick.toml",
        "wp-tumour.toml",
        "wp-sprouting.toml",
        "stability-map.toml",
        "wp-resolved-tumour.toml",
        "wp-resolved-tumour-mu100.toml",
        "resolved-check-tumour.toml",
    ):
        study = load_study(os.path.join(EXPERIMENTS, name))
        assert study.runs and all(r.config.params.noise == 0 for r in study.runs), name


def test_stable_substeps_keep_explicit_euler_within_its_limit(tmp_path):
    text = VALID.replace(
        'stepper = { name = "semi-implicit" }', 'stepper = { name = "pypde", solver = "euler" }\nsubsteps = "stable"'
    )
    text = text.replace("grid = [64]", "grid = [256]").replace("grid = 128", "grid = 512")
    study = load_study(_write(tmp_path, text))
    for r in (r for r in study.runs if r.role == "method"):
        p = r.config.params
        limit = explicit_dt_limit("euler", r.config.grid.spacing, p.D, p.M, p.mu)
        assert r.field_dt <= limit < r.dt / (r.substeps - 1)


# --- error measures on synthetic datasets ---------------------------------------------------------


def _dataset(n: int, f_of_x, positions, times=(0.5, 1.0)) -> xr.Dataset:
    """A run-like dataset on the paper's domain: f(time, x, y), position(cell_time, cell, axis)."""
    dx = 50.0 / n
    x = (np.arange(n) + 0.5) * dx
    y = -25.0 + (np.arange(n) + 0.5) * dx
    X, Y = np.meshgrid(x, y, indexing="ij")
    f = np.stack([f_of_x(X, Y) for _ in times])
    pos = np.broadcast_to(np.asarray(positions, float), (len(times), *np.shape(positions)))
    return xr.Dataset(
        {"f": (("time", "x", "y"), f), "position": (("cell_time", "cell", "axis"), pos)},
        coords={"time": list(times), "cell_time": list(times), "x": x, "y": y, "axis": ["x", "y"]},
    )


def test_identical_runs_have_zero_error():
    cells = [[1.0, 2.0], [3.0, -4.0]]
    a = _dataset(64, lambda X, Y: 1 - np.exp(-((X - 20) ** 2 + Y**2) / 4), cells)
    errors = run_errors(a, a.copy(deep=True), [0.5, 1.0])
    for name in ("field_l2", "field_max", "field_l2_degraded", "cells_rms", "vessel_area"):
        np.testing.assert_array_equal(errors[name], 0.0, err_msg=name)


def test_shifted_field_on_a_finer_grid_gives_the_expected_rms():
    """A linear field is interpolated exactly: f_ref = f + s/50 everywhere, so RMS = max = s/50."""
    s = 0.7
    coarse = _dataset(32, lambda X, Y: X / 50, [[0.0, 0.0]])
    fine = _dataset(128, lambda X, Y: (X + s) / 50, [[0.0, 0.0]])
    l2, mx, _ = field_errors(coarse.f.isel(time=0), fine.f.isel(time=0))
    assert l2 == pytest.approx(s / 50, rel=1e-12) and mx == pytest.approx(s / 50, rel=1e-12)
    a, b = common_grid(coarse.f.isel(time=0), fine.f.isel(time=0))
    assert a.shape == b.shape == (32, 32)  # mapped onto the coarser grid's cell centres
    np.testing.assert_allclose(b.x.values, coarse.x.values)


def test_a_localised_difference_gives_rms_by_its_area():
    """f differs by 1 on k of the N points: RMS = sqrt(k / N), max = 1."""
    n = 50
    base = _dataset(n, lambda X, Y: np.ones_like(X), [[0.0, 0.0]])
    bump = base.copy(deep=True)
    bump["f"][:, 10:20, 5:10] = 0.0  # 50 of 2500 points
    l2, mx, degraded = field_errors(bump.f.isel(time=1), base.f.isel(time=1))
    assert l2 == pytest.approx(math.sqrt(50 / 2500)) and mx == 1.0
    assert np.isnan(degraded)  # the reference (f = 1) has no degraded node


def test_degraded_rms_counts_only_where_the_reference_is_degraded():
    """The reference is degraded (f = 0.5) on 100 of 2500 nodes; f is off by 0.1 on 50 of them and by 1e-3
    on 1000 untouched ones: the degraded RMS is sqrt(50 * 0.1^2 / 100); the whole-domain RMS is far smaller."""
    n = 50
    ref = _dataset(n, lambda X, Y: np.ones_like(X), [[0.0, 0.0]])
    ref["f"][:, 0:10, 0:10] = 0.5
    run = ref.copy(deep=True)
    run["f"][:, 0:5, 0:10] += 0.1
    run["f"][:, 20:40, 0:50] += 1e-3
    l2, mx, degraded = field_errors(run.f.isel(time=0), ref.f.isel(time=0))
    assert degraded == pytest.approx(math.sqrt(50 * 0.1**2 / 100))
    assert l2 == pytest.approx(math.sqrt((50 * 0.1**2 + 1000 * 1e-6) / 2500))


def test_cell_rms_and_vessel_area_errors():
    ref = _dataset(50, lambda X, Y: np.where(X < 10, 0.0, 1.0), [[1.0, 1.0], [5.0, 5.0]])
    # cells moved by (3, 4) and (0, 0): RMS = sqrt((25 + 0) / 2)
    moved = _dataset(50, lambda X, Y: np.where(X < 20, 0.0, 1.0), [[4.0, 5.0], [5.0, 5.0]])
    assert cells_rms(moved.position.isel(cell_time=0), ref.position.isel(cell_time=0)) == pytest.approx(math.sqrt(12.5))
    # vessel (f < 0.5): x < 10 in the reference, x < 20 here: twice the area
    assert vessel_area_error(moved.f.isel(time=0), ref.f.isel(time=0)) == pytest.approx(1.0)
    # a lower vessel bar (f < 0.9) counts the same areas here; a reference without vessel gives NaN
    assert vessel_area_error(moved.f.isel(time=0), ref.f.isel(time=0), threshold=0.9) == pytest.approx(1.0)
    intact = _dataset(50, lambda X, Y: np.full_like(X, 0.95), [[0.0, 0.0]])
    assert np.isnan(vessel_area_error(moved.f.isel(time=0), intact.f.isel(time=0), threshold=0.9))
    # no snapshot at the requested time: NaN, not an error of 0
    errors = run_errors(moved, ref, [0.75])
    assert all(np.isnan(v[0]) for v in errors.values())


# --- fronts, interpolation, fits ----------------------------------------------------------------------


def test_time_at_error_interpolates_in_log_log_along_the_front():
    cost, err = [1.0, 10.0, 5.0], [1e-1, 1e-3, 2e-1]  # the third point is beaten by a cheaper one
    np.testing.assert_array_equal(pareto_front(cost, err), [0, 1])
    t, flag = time_at_error(cost, err, 1e-2)
    assert flag == "" and t == pytest.approx(10**0.5)
    assert time_at_error(cost, err, 0.5) == (1.0, "<=")
    assert np.isnan(time_at_error(cost, err, 1e-4)[0])
    assert fit_order([1, 2, 4], [3, 6, 12]) == pytest.approx(1.0)


def test_the_clock_stamps_steps_and_enforces_the_budget():
    clock = RunClock(3, budget=1e9)
    for step in range(4):
        clock(step, 3)
    elapsed = clock.elapsed([0, 3])
    assert elapsed[0] == 0 and elapsed[1] >= 0
    tight = RunClock(10, budget=0.0)
    tight(0, 10)
    with pytest.raises(BudgetExceeded, match="budget of 0 s exceeded at step 1"):
        tight(1, 10)


# --- a tiny work-precision study ------------------------------------------------------------------

TINY = """
[experiment]
name = "tiny"
scene = "tumour"

[study]
kind = "work-precision"
times = [0.2, 0.4]
budget = 120.0

[params]
noise = 0.0

[time]
t_end = 0.4

[study.reference]
stepper = { name = "semi-implicit" }
dt = 0.0000625
grid = 128
check_grid = 64

[[study.method]]
label = "semi-implicit"
stepper = { name = "semi-implicit" }
dt = [0.008, 0.004, 0.002, 0.001]
grid = [32, 64]

[[study.method]]
label = "semi-implicit, explicit_safety = 0"
stepper = { name = "semi-implicit", explicit_safety = 0.0 }
dt = [0.008, 0.004, 0.002]
grid = [64]

[[study.method]]
label = "starved"          # a budget no run can meet: recorded as failed, the study goes on
stepper = { name = "semi-implicit", cg_rtol = 1e-9 }
dt = [0.002]
grid = [64]
budget = 1e-9

[study.charts]
times = [0.4]
measures = ["field_l2"]
"""


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tiny")
    path = folder / "tiny.toml"
    path.write_text(textwrap.dedent(TINY))
    out = folder / "out"
    assert study_main([str(path), "--out", str(out), "--quiet", "--serial"]) == 0
    return path, out


def test_work_precision_study_writes_its_table(tiny_study):
    _, out = tiny_study
    table = read_table(out / "analysis" / "workprecision.nc")
    assert (out / "analysis" / "workprecision.csv").stat().st_size > 0
    assert len(list(out.glob("*.nc"))) == len({str(r) for r in table["run_id"].values})  # runs, not tables
    starved = rows_where(table, method="starved")
    assert table["status"].values[starved].tolist() == ["failed"]
    assert table["failure_kind"].values[starved].tolist() == ["budget"]
    assert np.all(np.isnan(table["field_l2"].values[starved]))
    ok = np.intersect1d(rows_where(table, role="method"), rows_where(table, status="completed"))
    assert np.all(np.isfinite(table["compute_time"].values[ok]))
    assert np.all(table["field_l2_grid"].values[ok] > 0)
    assert "total error: reference at 2 dt_ref changes it by" in table.attrs["convergence_summary"]


def test_semi_implicit_is_first_order_in_dt_on_the_study(tiny_study):
    _, out = tiny_study
    table = read_table(out / "analysis" / "workprecision.nc")
    rows = np.intersect1d(rows_where(table, role="method", method="semi-implicit"), rows_where(table, grid="64x64"))
    for name in ("field_l2_grid", "cells_rms_grid"):
        order = fit_order(table["dt"].values[rows], value_at(table, name, rows, 0.4))
        assert abs(order - 1.0) < 0.25, (name, order)


def test_charts_are_log_log_with_a_line_per_method_and_labelled_points(tiny_study):
    _, out = tiny_study
    png = out / "figures" / "workprecision_field_l2_t0.4.png"
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert (out / "figures" / "error_vs_dt_field_l2_t0.4.png").stat().st_size > 10_000
    assert (out / "figures" / "error_vs_dx_field_l2_t0.4.png").stat().st_size > 10_000
    table = read_table(out / "analysis" / "workprecision.nc")
    fig = charts.workprecision_figure(table, "field_l2", 0.4)
    panel = next(ax for ax in fig.axes if ax.get_title().startswith("time error on 64²"))
    assert panel.get_xscale() == panel.get_yscale() == "log"
    lines = [line.get_label() for line in panel.get_lines() if isinstance(line, Line2D)]
    assert sorted(lines) == ["semi-implicit", "semi-implicit, explicit_safety = 0"]  # the starved one has no point
    labels = [t.get_text() for t in panel.texts]
    assert len(labels) == 4 + 3 and "0.002, 64²" in labels
    footer = " ".join(t.get_text() for t in fig.texts)
    assert "FAILED: starved, 64², dt = 0.002: budget" in footer and "noise off" in footer
    # no py-pde solver to compare with: the headline is the cheapest run reaching each total-error level
    first = {level: suggest(table, level, "field_l2", 0.4) for level in (1e-2, 1e-3)}
    expected = [
        f"<= {level:g} from {p[0]['grid'].split('x')[0]}², dt {p[0]['dt']:g}" if p else f"<= {level:g} by no run"
        for level, p in first.items()
    ]
    assert "headline, total error: " in footer and all(e in footer for e in expected), footer
    # the total-error panel draws the reference's own error: below it an error is not resolved
    floor, _ = reference_error(table, "field_l2", 0.4)
    total_panel = next(ax for ax in fig.axes if ax.get_title().startswith("total error vs the reference"))
    assert np.isfinite(floor) and any(t.get_text() == "the reference's own error" for t in total_panel.texts)
    assert any(np.allclose(line.get_ydata(), floor) for line in total_panel.get_lines())
    dt_fig = charts.dt_order_figure(table, "field_l2", 0.4)
    legend = [t.get_text() for ax in dt_fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("semi-implicit: order ") for t in legend)


def test_rerun_skips_finished_runs(tiny_study, capsys):
    path, out = tiny_study
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("*.nc")}
    table = read_table(out / "analysis" / "workprecision.nc")
    capsys.readouterr()
    assert study_main([str(path), "--out", str(out), "--serial"]) == 0
    assert "nothing to run" in capsys.readouterr().out
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.nc")} == before
    again = read_table(out / "analysis" / "workprecision.nc")
    np.testing.assert_array_equal(table["field_l2"].values, again["field_l2"].values)


# --- stability map ----------------------------------------------------------------------------------

MAP = """
[experiment]
name = "tiny-map"
scene = "tumour"

[study]
kind = "stability"
steps = 100
budget = 60.0

[params]
noise = 0.0

[study.map]
dt = [0.0002, 0.008]
grid = [64, 128]

[[study.method]]
label = "semi-implicit"
stepper = { name = "semi-implicit" }

[[study.method]]
label = "explicit Euler"
stepper = { name = "pypde", solver = "euler", backend = "numpy" }
"""


def test_stability_map_detects_explicit_euler_beyond_its_limit(tmp_path):
    # the points, from the explicit limit: dt / dt_max is far below 1 or far above it (H <= ~1 at a cell)
    ratio = {
        (n, dt): 1.0 / explicit_h_limit([50 / n] * 2, dt, 1.0, 1.0, 10.0) for n in (64, 128) for dt in (2e-4, 8e-3)
    }
    assert ratio[(128, 8e-3)] > 10 and ratio[(64, 2e-4)] < 0.05 and ratio[(128, 2e-4)] < 0.5
    assert ratio[(64, 8e-3)] < 1
    study = load_study(_write(tmp_path, MAP))
    assert all(r.config.stepper.allow_unstable and r.substeps == 1 for r in study.runs if r.method == "explicit Euler")
    out = tmp_path / "out"
    assert cli_main(["run", str(tmp_path / "study.toml"), "--out", str(out), "--serial", "--quiet"]) == 0
    table = read_stability(out / "analysis" / "stability.nc")
    euler = outcome(table, "explicit Euler")
    assert euler[("128x128", 0.008)] in ("band", "non-finite", "energy")
    assert all(euler[k] == "stable" for k in [("64x64", 0.0002), ("64x64", 0.008), ("128x128", 0.0002)])
    assert set(outcome(table, "semi-implicit").values()) == {"stable"}
    row = np.flatnonzero(
        (table["method"].values == "explicit Euler")
        & (table["grid"].values == "128x128")
        & (table["dt"].values == 0.008)
    )[0]
    assert 0 < table["failure_step"].values[row] <= 100 and table["failure_reason"].values[row]
    assert table["dt_over_limit"].values[row] > 10
    assert table.sizes["row"] == 8
    png = out / "figures" / "stability_map.png"
    assert png.stat().st_size > 10_000
    fig = charts.stability_figure(table)
    assert all(ax.get_xscale() == "log" for ax in fig.axes if ax.get_visible())


# --- suggest ----------------------------------------------------------------------------------------


def _synthetic_table(extra=()):
    """A results table: rows (method, grid, dt, error, cost) as a study would write them, then ``extra`` rows."""
    rows = [  # role, method, grid, n, dt, status, field_l2 at t = 1, compute time
        ("reference", "reference", "256x256", 256, 1e-4, "completed", 0.0, 500.0),
        ("method", "a", "64x64", 64, 0.004, "completed", 3e-2, 1.0),  # cheapest, too inaccurate
        ("method", "a", "128x128", 128, 0.004, "completed", 8e-3, 4.0),  # cheapest that meets 1e-2
        ("method", "a", "128x128", 128, 0.002, "completed", 6e-3, 8.0),
        ("method", "b", "128x128", 128, 0.004, "completed", 9e-3, 6.0),
        ("method", "b", "64x64", 64, 0.002, "failed", np.nan, np.nan),
        ("method", "a", "256x256", 256, 0.004, "completed", 1e-4, 2.0),  # on the reference grid: no total error
        *extra,
    ]
    cols = list(zip(*rows))
    table = xr.Dataset(
        {
            "role": ("row", np.array(cols[0], object)),
            "method": ("row", np.array(cols[1], object)),
            "grid": ("row", np.array(cols[2], object)),
            "points": ("row", np.array(cols[3]) ** 2),
            "dt": ("row", np.array(cols[4])),
            "dx": ("row", 50.0 / np.array(cols[3])),
            "status": ("row", np.array(cols[5], object)),
            "wall_time": ("row", np.array(cols[7]) + 1.0),
            "field_l2": (("row", "time"), np.array(cols[6])[:, None]),
            "compute_time": (("row", "time"), np.array(cols[7])[:, None]),
        },
        coords={"row": np.arange(len(rows)), "time": [1.0]},
        attrs={
            "format": FORMAT,
            "scene": "tumour",
            "reference_points": 256**2,
            "reference": "synthetic",
            "noise": "noise off",
        },
    )
    return table


def test_evidence_names_the_grids_without_a_dt_check_once():
    """A study without per-grid dt checks says so in one line, not once per grid; checked grids keep their own."""
    ev = {
        "measure": "field_l2",
        "time": 10.0,
        "dt_change": 1e-4,
        "min_total": 1e-3,
        "grid_change": np.nan,
        "grids": {
            "128x128": {"dt_change": np.nan, "min_time": np.nan},
            "256x256": {"dt_change": 2e-4, "min_time": 1e-2},
            "512x512": {"dt_change": np.nan, "min_time": np.nan},
        },
    }
    lines = evidence_text(ev).splitlines()
    unchecked = [line for line in lines if "no completed dt-check run" in line]
    assert unchecked == [
        "  time error on 128x128, 512x512: same-grid reference at 2 dt_ref changes it by n/a: no "
        "completed dt-check run (check_time / check_each_grid = false, or it failed)"
    ]
    assert (
        "  time error on 256x256: same-grid reference at 2 dt_ref changes it by 0.0002 = 0.02 x the smallest "
        "charted error 0.01: converged" in lines
    )


def test_suggest_picks_the_cheapest_grid_and_dt_meeting_the_tolerance(tmp_path, capsys):
    table = _synthetic_table()
    picks = suggest(table, 1e-2, "field_l2")
    assert [(p["method"], p["grid"], p["dt"]) for p in picks] == [
        ("a", "128x128", 0.004),
        ("b", "128x128", 0.004),
        ("a", "128x128", 0.002),
    ]
    assert suggest(table, 1e-1)[0]["grid"] == "64x64"
    assert suggest(table, 1e-3) == []
    path = tmp_path / "workprecision.nc"
    table.to_netcdf(path)
    assert suggest_main(["tumour", "--tol", "1e-2", "--data", str(path)]) == 0
    printed = capsys.readouterr().out
    assert "use grid 128x128 (dx = 0.3906), dt = 0.004, a: error 0.008" in printed
    assert "4 s" in printed
    capsys.readouterr()
    assert suggest_main(["tumour", "--tol", "1e-3", "--data", str(path)]) == 1
    assert "the closest: grid 128x128 (dx = 0.3906), dt = 0.002, a: error 0.006" in capsys.readouterr().out
    assert suggest_main(["sprouting", "--tol", "1e-2", "--data", str(path)]) == 2


def test_suggest_counts_the_reference_own_error(tmp_path, capsys):
    """An error is only as good as its reference: the reference's dt check adds to each error before it meets a tol."""
    table = _synthetic_table(
        extra=[
            ("reference-dt-check", "reference", "256x256", 256, 2e-4, "completed", 3e-3, 900.0),
            ("method", "a", "192x192", 192, 0.004, "completed", 1e-3, 30.0),  # below the reference's own error
        ]
    )
    assert reference_error(table, "field_l2", 1.0) == (
        3e-3,
        "dt check 0.003; not measured: space (no rate: fewer than two coarser grids)",
    )
    # 8e-3 and 9e-3 no longer meet 1e-2 once the reference's 3e-3 is added; 6e-3 and 1e-3 do
    picks = suggest(table, 1e-2, "field_l2")
    assert [(p["grid"], p["dt"]) for p in picks] == [("128x128", 0.002), ("192x192", 0.004)]
    assert picks[1]["error"] == 1e-3 and picks[1]["bound"] == pytest.approx(4e-3)
    assert suggest(table, 3.5e-3, "field_l2") == []  # 1e-3 measured, but it may be as large as 4e-3
    path = tmp_path / "workprecision.nc"
    table.to_netcdf(path)
    assert suggest_main(["tumour", "--tol", "5e-3", "--data", str(path)]) == 0
    printed = capsys.readouterr().out
    assert (
        "use grid 192x192 (dx = 0.2604), dt = 0.004, a: error 0.001 (at most 0.004 with the reference's own "
        "error 0.003; below the reference's own error, so not resolved by it)"
    ) in printed
    assert "its own error: dt check 0.003; not measured: space" in printed
    text = total_error_text(table)
    assert "- f RMS: dt check 0.003; not measured: space" in text.replace(measure_text("field_l2", 0.5), "f RMS")
    assert "<= 0.01: 128x128 dt 0.002 (a), 192x192 dt 0.004 (a)" in text
    assert "a level counts each error plus the reference's own error, 0.003" in charts.total_headline_text(
        table, "field_l2", 1.0
    )


def test_suggest_answers_per_parameter_set_from_the_finest_reference(tmp_path, capsys):
    """Tables of mu = 10 and mu = 100 are never mixed; of two mu = 10 tables the finer reference answers."""

    def save(name, mu, reference_points, scale):
        table = _synthetic_table()
        table["field_l2"] = table["field_l2"] * scale
        table.attrs.update(
            params_json=json.dumps({"M": 1.0, "mu": mu}), reference_points=reference_points, reference=f"ref {name}"
        )
        path = tmp_path / f"{name}.nc"
        table.to_netcdf(path)
        return str(path)

    coarse10 = save("coarse10", 10.0, 128**2, 0.1)  # its errors look small against a coarse reference
    fine10 = save("fine10", 10.0, 256**2, 1.0)
    fine100 = save("fine100", 100.0, 256**2, 10.0)  # nothing meets 1e-2 at mu = 100
    assert suggest_main(["tumour", "--tol", "1e-2", "--data", coarse10, fine10, fine100]) == 0
    printed = capsys.readouterr().out
    assert f"tumour (mu = 10.0): not used: {coarse10}" in printed
    assert "tumour (mu = 10.0): f, RMS over the domain within 0.01" in printed
    assert "use grid 128x128 (dx = 0.3906), dt = 0.004, a: error 0.008" in printed  # the fine table's row
    assert f"tumour (mu = 100.0): no run in {fine100}" in printed
    assert suggest_main(["tumour", "--tol", "1e-2", "--data", fine100]) == 1
    capsys.readouterr()
    # a finer reference that measured only one run (a convergence check of the others' reference) answers for
    # that run and sets aside nothing else; a table without the time asked is set aside, saying so
    check = _synthetic_table().isel(row=[0, 6])  # the 256 x 256 run, against 512 x 512
    check["field_l2"] = check["field_l2"] * 0 + 1e-3
    check["compute_time"] = check["compute_time"] * 0 + 100.0
    check.attrs.update(params_json=json.dumps({"M": 1.0, "mu": 10.0}), reference_points=512**2, reference="ref check")
    check_path = str(tmp_path / "check.nc")
    check.to_netcdf(check_path)
    late = _synthetic_table().assign_coords(time=[2.0])
    late.attrs.update(params_json=json.dumps({"M": 1.0, "mu": 10.0}), reference="ref late")
    late_path = str(tmp_path / "late.nc")
    late.to_netcdf(late_path)
    assert suggest_main(["tumour", "--tol", "1e-2", "--time", "1", "--data", fine10, check_path, late_path]) == 0
    printed = capsys.readouterr().out
    assert f"not used: {late_path} (reference ref late): no errors at t = 1" in printed
    assert f"not used: {fine10}" not in printed and f"not used: {check_path}" not in printed
    assert "use grid 128x128 (dx = 0.3906), dt = 0.004, a: error 0.008" in printed
    assert (
        "or  grid 256x256 (dx = 0.1953), dt = 0.004, a: error 0.001 (the reference's own error is not measured), compute time to t = 1: 100 s"
        in printed
    )


def test_total_error_table_lists_every_coarser_method_row_and_the_levels_each_reaches(tmp_path):
    from angio_sweep.analysis.workprecision import total_error_text, write_total_error

    table = _synthetic_table()
    text = total_error_text(table, ["field_l2"])
    lines = text.splitlines()
    assert "| a | 128x128 | 0.004 | 0.008 | 4 | completed |" in lines
    assert "| b | 64x64 | 0.002 | - | - | failed |" in lines  # a failure is a row, not a gap
    assert not any("256x256" in line for line in lines if line.startswith("|"))  # the reference grid: no total error
    assert "- f, RMS over the domain <= 0.01: 128x128 dt 0.002 (a), 128x128 dt 0.004 (a), 128x128 dt 0.004 (b)" in lines
    assert "- f, RMS over the domain <= 0.001: none" in lines
    path = write_total_error(table, tmp_path, ["field_l2"])
    assert path.read_text() == text


@pytest.mark.parametrize("p", [1.0, 2.0, 2.7])
def test_reference_relative_order_recovers_the_order_from_errors_against_a_finer_run(p):
    """e(dx) = C dx^p measured against a reference at dx_ref: the order comes back whatever the grid ratios,
    and so does the reference's own error C dx_ref^p (the estimate the convergence summary prints)."""
    from angio_sweep.analysis.workprecision import reference_relative_order

    c, dx_ref = 3.0, 0.05
    dx = np.array([50 / 512, 50 / 384])  # the 1000^2 study: ratios 1.95 and 2.60 to the reference
    measured = c * (dx**p - dx_ref**p)
    order = reference_relative_order(dx[1] / dx_ref, dx[0] / dx_ref, measured[1] / measured[0])
    assert order == pytest.approx(p, rel=1e-9)
    assert measured[0] / ((dx[0] / dx_ref) ** order - 1) == pytest.approx(c * dx_ref**p, rel=1e-8)
    # errors that do not fall with dx give no order
    assert np.isnan(reference_relative_order(dx[1] / dx_ref, dx[0] / dx_ref, 1.0))


# --- the shipped quick study, end to end ------------------------------------------------------------


@pytest.mark.slow
def test_quick_study_runs_end_to_end(tmp_path, capsys):
    assert study_main([os.path.join(EXPERIMENTS, "wp-quick.toml"), "--out", str(tmp_path)]) == 0
    table = read_table(tmp_path / "analysis" / "workprecision.nc")
    assert set(table["status"].values) == {"completed"}
    euler = np.intersect1d(rows_where(table, method="py-pde explicit Euler"), rows_where(table, grid="64x64"))
    semi = np.intersect1d(rows_where(table, role="method", method="semi-implicit"), rows_where(table, grid="64x64"))
    for rows in (euler, semi):
        order = fit_order(table["dt"].values[rows], value_at(table, "field_l2_grid", rows, 1.0))
        assert abs(order - 1.0) < 0.25, order
    assert len(list((tmp_path / "figures").glob("*.png"))) == 2 * 2 * 3
    assert "analysis/workprecision.nc" in capsys.readouterr().out  # where the table went


@pytest.mark.parametrize("content", [b"not netCDF at all\n", None])
def test_charts_only_with_a_bad_table_is_an_input_error(tmp_path, capsys, content):
    """--charts-only on a file that is no table (or none at all): exit 2 naming the file, nothing written."""
    table = tmp_path / "analysis" / "workprecision.nc"
    if content is not None:
        table.parent.mkdir()
        table.write_bytes(content)
    assert study_main([os.path.join(EXPERIMENTS, "wp-quick.toml"), "--out", str(tmp_path), "--charts-only"]) == 2
    assert str(table) in capsys.readouterr().err
    written = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    assert written == (["analysis", "analysis/workprecision.nc"] if content is not None else [])


def test_analysis_tables_are_labelled_like_the_run_files():
    import numpy as np
    import xarray as xr

    from angio_sweep.analysis.labels import label_table

    table = xr.Dataset(
        {
            "dt": ("row", [0.002]),
            "status": ("row", np.array(["completed"], dtype=object)),
            "compute_time": (("row", "time"), [[1.0]], {"long_name": "compute time", "units": "s"}),
            "cells_rms": (("row", "time"), [[0.1]], {"long_name": "error of the cells", "units": "length unit"}),
            "field_l2": (("row", "time"), [[0.1]], {"long_name": "error of f", "units": "1"}),
        },
        coords={"row": [0], "time": ("time", [1.0], {"long_name": "error time", "units": "time unit"})},
    )
    label_table(table)
    assert table["dt"].attrs == {"long_name": "time step [time unit]", "model_units": "time unit"}
    assert table["cells_rms"].attrs["long_name"] == "error of the cells [length unit]"
    assert table["compute_time"].attrs["units"] == "s" and "units" not in table["field_l2"].attrs
    assert table["time"].attrs["long_name"] == "error time [time unit]" and table["row"].attrs["long_name"]
    assert all(v.attrs.get("long_name") for v in table.variables.values())


def test_ship_table_writes_a_study_table_that_suggest_reads_as_the_study(tiny_study, tmp_path, capsys):
    """``ship-table`` on a study folder: its CSV + JSON read back as the study's table, with the runs' provenance."""
    from angio_sweep.analysis.workprecision.shipped import read_shipped

    _, out = tiny_study
    table = read_table(out / "analysis" / "workprecision.nc")
    assert table.attrs["smoke"] == 0  # [study] smoke not set
    assert cli_main(["ship-table", str(out), "--name", "tiny-copy", "--out", str(tmp_path)]) == 0
    assert "wrote " in capsys.readouterr().out
    shipped = read_shipped(tmp_path / "tiny-copy.json")
    prov = json.loads(shipped.attrs["provenance_json"])
    ref = rows_where(table, role="reference")[0]
    assert prov["study"] == "tiny" and prov["reference"]["grid"] == table["grid"].values[ref] == "128x128"
    assert prov["reference"]["dt"] == table["dt"].values[ref] and prov["reference"]["space_order"] == 4  # the default
    assert prov["methods"] == ["semi-implicit", "semi-implicit, explicit_safety = 0", "starved"]
    assert prov["dates"][:4].isdigit() and prov["angio_sweep_version"] and prov["commit"]
    for t in (0.2, 0.4):
        assert suggest(shipped, 1e-2, "field_l2", t) == suggest(table, 1e-2, "field_l2", t)
    assert cli_main(["ship-table", str(tmp_path)]) == 2  # no study table there
    assert "no work-precision table" in capsys.readouterr().err
