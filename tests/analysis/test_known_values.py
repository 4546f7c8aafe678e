"""The numbers the analysis reports, against values known in closed form: fitted orders of series of known
slope, the reference's Richardson-type error estimate on a known error sequence, SALib's samplers and
estimators called through the design against a direct SALib call, metrics, interpolation and the stability
limit on grids with dx != dy and in d = 1, and the work-precision tables' verdicts, fronts, selections,
tolerances and labels to the value (each kills mutants the mutation run found alive)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from angio_sweep.analysis.errors import cells_rms, common_grid, field_errors
from angio_sweep.analysis.metrics import vessel_area, vessel_length
from angio_sweep.analysis.workprecision import convergence_evidence, fit_order, reference_error
from angio_sweep.analysis.workprecision.orders import reference_relative_order, spatial_sequence
from angio_sweep.sweep import designs

# --- fitted orders ------------------------------------------------------------------------------------


@pytest.mark.parametrize("p", [0.5, 1.0, 2.0, 4.0, -1.0])
def test_fit_order_returns_the_slope_of_a_power_law(p):
    x = np.array([0.4, 0.2, 0.1, 0.05, 0.025])
    assert fit_order(x, 3.7 * x**p) == pytest.approx(p, rel=1e-12)


def test_fit_order_leaves_out_exactly_the_points_it_cannot_take_a_log_of():
    x = np.array([0.0, 0.1, 0.2, -0.3, 0.4, np.nan, 0.8, 1.6])
    y = 2.0 * np.abs(x) ** 2
    y[[4]] = 0.0  # a zero error at x = 0.4: no log, left out (it would pull any fit)
    y[7] = np.inf
    # kept: 0.1, 0.2, 0.8 (0 and -0.3 are not positive, 0.4 has y = 0, nan and inf are not finite)
    assert fit_order(x, y) == pytest.approx(2.0, rel=1e-12)
    # two points are enough; one point, or one abscissa twice, is not
    assert fit_order([0.1, 0.2], [1.0, 4.0]) == pytest.approx(2.0, rel=1e-12)
    assert np.isnan(fit_order([0.1], [1.0]))
    assert np.isnan(fit_order([0.1, 0.1, 0.0], [1.0, 2.0, 3.0]))


def test_fit_order_is_the_least_squares_slope_of_a_noisy_series():
    x = np.array([1.0, 2.0, 4.0, 8.0])
    y = x**2 * np.exp([0.1, -0.1, -0.1, 0.1])  # log-residuals +-0.1: symmetric about the line, slope unchanged
    assert fit_order(x, y) == pytest.approx(2.0, rel=1e-12)


# --- the order against a finer reference, and the reference's own error -------------------------------


@pytest.mark.parametrize("p", [0.7, 1.0, 2.0, 4.0, 9.0])
@pytest.mark.parametrize("ratios", [(2.0, 4.0), (1.3, 1.95), (3.0, 9.0)])
def test_reference_relative_order_inverts_the_ratio_of_errors_against_a_reference(p, ratios):
    b, a = ratios
    ratio = (a**p - 1) / (b**p - 1)
    assert reference_relative_order(a, b, ratio) == pytest.approx(p, rel=1e-9)


def test_reference_relative_order_is_nan_where_no_order_fits():
    a, b = 4.0, 2.0
    limit = np.log(a) / np.log(b)  # the ratio as p -> 0: an error that falls with dx is above it
    assert np.isnan(reference_relative_order(a, b, limit))
    assert np.isnan(reference_relative_order(a, b, 0.9 * limit))
    assert reference_relative_order(a, b, 1.001 * limit) < 0.01
    assert np.isnan(reference_relative_order(a, b, (a**70 - 1) / (b**70 - 1)))  # beyond order 64: none
    assert reference_relative_order(a, b, (a**60 - 1) / (b**60 - 1)) == pytest.approx(60.0, rel=1e-9)
    for bad in [(b, a, 3.0), (a, 1.0, 3.0), (a, a, 3.0), (np.nan, b, 3.0), (a, b, np.inf)]:
        assert np.isnan(reference_relative_order(*bad)), bad


def _study_table(p: float, c: float, dt_change: float, scheme: int | None = None) -> tuple[xr.Dataset, float]:
    """A work-precision table whose errors against the reference are known: the reference at dx_ref, its grid
    check one grid coarser and a same-grid reference one coarser again, errors c (dx^p - dx_ref^p); ``scheme``:
    the reference stepper's space_order as the table records it (None: not recorded, read as 2)."""
    dx_ref = 0.05
    rows = [  # role, grid, points, dx
        ("reference", "ref", 1000, dx_ref),
        ("reference-dt-check", "ref", 1000, dx_ref),
        ("reference-grid-check", "g1", 500, 0.1),
        ("grid-reference", "g2", 250, 0.2),
        ("method", "g1", 500, 0.1),
        ("method", "g2", 250, 0.2),
        ("grid-reference-dt-check", "g1", 500, 0.1),
    ]
    dx = np.array([r[3] for r in rows])
    space = c * (dx**p - dx_ref**p)
    err = space.copy()
    err[0], err[1] = 0.0, dt_change
    err[4:6] += 1e-3  # the methods: a time error on top
    grid_err = np.zeros(len(rows))
    grid_err[4:6] = 1e-3
    grid_err[6] = 2e-4
    table = xr.Dataset(
        {
            "role": ("row", [r[0] for r in rows]),
            "grid": ("row", [r[1] for r in rows]),
            "points": ("row", [r[2] for r in rows]),
            "dx": ("row", dx),
            "field_l2": (("row", "time"), np.stack([err, 10 * err], axis=1)),
            "field_l2_grid": (("row", "time"), np.stack([grid_err, grid_err], axis=1)),
        },
        coords={"time": [1.0, 2.0]},
        attrs={"reference_points": 1000},
    )
    if scheme is not None:
        table["stepper_json"] = ("row", [json.dumps({"space_order": scheme})] * len(rows))
    return table, c * dx_ref**p


@pytest.mark.parametrize("p", [2, 4])
def test_the_reference_error_estimate_recovers_a_known_error_sequence(p):
    """Errors c (dx^p - dx_ref^p) on the coarser grids of a scheme of order p: the observed order is p and the
    reference's own spatial error c dx_ref^p (Richardson's extrapolation); the time part is the dt check's change."""
    table, own = _study_table(p, c=3.0, dt_change=1e-5, scheme=p)
    dx, err = spatial_sequence(table, "field_l2", 1.0)
    np.testing.assert_array_equal(dx, [0.1, 0.2])  # the coarser grids' same-grid references, finest first
    ev = convergence_evidence(table, "field_l2", 1.0)
    assert ev["space_order"] == pytest.approx(p, rel=1e-9)
    assert ev["space_ratio"] == pytest.approx((4.0**p - 1) / (2.0**p - 1), rel=1e-12)
    assert ev["space_estimate"] == pytest.approx(own, rel=1e-8)
    assert ev["dt_change"] == pytest.approx(1e-5, rel=1e-12)
    assert ev["grid_change"] == pytest.approx(err[0], rel=1e-12)
    assert ev["min_total"] == pytest.approx(err[0] + 1e-3, rel=1e-12)
    assert ev["grids"]["g1"] == pytest.approx({"dt_change": 2e-4, "min_time": 1e-3})
    assert np.isnan(ev["grids"]["g2"]["dt_change"])  # no dt check on g2
    total, text = reference_error(table, "field_l2", 1.0)
    assert total == pytest.approx(1e-5 + own, rel=1e-8)
    assert text == f"dt check {1e-5:.2g} + space {own:.2g}"
    # the second time reads its own column (10 x the errors): same order, 10 x the estimate
    later = convergence_evidence(table, "field_l2", 2.0)
    assert later["space_order"] == pytest.approx(p, rel=1e-9)
    assert later["space_estimate"] == pytest.approx(10 * own, rel=1e-8)


@pytest.mark.parametrize(("p", "scheme"), [(1.5, 2), (4.0, 2), (0.5, 2), (2.0, 4)])
def test_the_reference_error_estimate_takes_the_lower_order_and_names_a_lower_observed_one(p, scheme):
    """The extrapolation uses the lower of the observed order and the reference scheme's (the larger estimate:
    no scheme converges faster than its order); an observed order more than one below the scheme's is named."""
    table, _ = _study_table(p, c=3.0, dt_change=1e-5, scheme=scheme)
    dx, err = spatial_sequence(table, "field_l2", 1.0)
    ev = convergence_evidence(table, "field_l2", 1.0)
    assert ev["space_order"] == pytest.approx(p, rel=1e-9)
    assert ev["space_order_nominal"] == scheme
    assert ev["space_estimate"] == pytest.approx(err[0] / ((dx[0] / 0.05) ** min(p, scheme) - 1), rel=1e-9)
    _, text = reference_error(table, "field_l2", 1.0)
    named = f"the grids' observed order in space ({p:.2g}) is below the scheme's ({scheme:g})"
    assert (named in text) == (p < scheme - 1)


def test_a_stepper_that_does_not_record_its_order_is_second_order():
    table, _ = _study_table(2.0, c=3.0, dt_change=1e-5, scheme=4)
    assert convergence_evidence(table, "field_l2", 1.0)["space_order_nominal"] == 4
    table["stepper_json"] = ("row", [json.dumps({"name": "semi-implicit"})] * table.sizes["row"])
    assert convergence_evidence(table, "field_l2", 1.0)["space_order_nominal"] == 2


def test_the_reference_error_names_what_it_could_not_measure():
    table, own = _study_table(2.0, c=3.0, dt_change=np.nan)
    total, text = reference_error(table, "field_l2", 1.0)
    assert total == pytest.approx(own, rel=1e-8)
    assert text == f"space {own:.2g}; not measured: time (no dt check)"
    flat = table.copy(deep=True)
    flat["field_l2"].values[3] = flat["field_l2"].values[2]  # the error does not fall with dx: no order
    total, text = reference_error(flat, "field_l2", 1.0)
    assert total == pytest.approx(np.nan, nan_ok=True)
    assert "space (no positive order fits the coarser grids' errors)" in text
    one = table.isel(row=[0, 1, 2, 4])  # one coarser grid: no rate
    assert "space (no rate: fewer than two coarser grids)" in reference_error(one, "field_l2", 1.0)[1]


def test_a_grid_check_that_agrees_exactly_gives_no_rate():
    """A zero error on the grid check one coarser than the reference: no ratio of errors (NaN, not inf), so no
    order and no spatial estimate; the text says no positive order fits."""
    table, _ = _study_table(2.0, c=3.0, dt_change=1e-5)
    table["field_l2"].values[2] = 0.0  # the reference-grid-check row
    ev = convergence_evidence(table, "field_l2", 1.0)
    assert ev["space_error"][0] == 0.0
    assert np.isnan(ev["space_ratio"]) and np.isnan(ev["space_order"]) and np.isnan(ev["space_estimate"])
    assert "space (no positive order fits the coarser grids' errors)" in reference_error(table, "field_l2", 1.0)[1]


def test_the_verdict_on_a_change_against_the_smallest_error_at_its_bounds():
    """Converged below 0.2 x the smallest charted error, marginal below 0.5, NOT converged from 0.5 on; n/a
    without two finite numbers or a positive smallest error."""
    from angio_sweep.analysis.workprecision.orders import _verdict

    words = {c: _verdict(c, 1.0).rsplit(": ", 1)[1] for c in (0.19, 0.2, 0.49, 0.5, 3.0)}
    assert words == {0.19: "converged", 0.2: "marginal", 0.49: "marginal", 0.5: "NOT converged", 3.0: "NOT converged"}
    assert _verdict(0.5, 4.0) == "0.5 = 0.12 x the smallest charted error 4: converged"
    for change, smallest in [(1.0, 0.0), (1.0, -1.0), (np.nan, 1.0), (1.0, np.inf)]:
        assert _verdict(change, smallest) == "n/a"


def test_the_evidence_in_words_for_each_state_of_the_spatial_checks():
    from angio_sweep.analysis.workprecision.orders import _space_text, evidence_text

    ev = {
        "measure": "field_l2",
        "time": 10.0,
        "dt_change": 1e-4,
        "min_total": 1e-3,
        "grid_change": 2e-3,
        "space_ratio": 3.9,
        "space_order": 1.96,
        "space_order_nominal": 2.0,
        "space_estimate": 6.5e-4,
        "grids": {"64x64": {"dt_change": 5e-5, "min_time": 1e-3}},
    }
    rate = "one grid coarser changes it by 0.002, the refinement before by 3.9 x more (order 1.96; the scheme's 2)"
    space = f"{rate}; if that rate holds, the reference's own spatial error is about 0.00065 = 0.65 x the smallest "
    space += "charted error 0.001: NOT converged"
    assert _space_text(ev) == space
    assert _space_text({**ev, "space_estimate": np.nan}) == f"{rate}: the spatial error does NOT fall: NOT converged"
    assert _space_text({**ev, "space_ratio": np.nan}) == (
        "one grid coarser changes it by 0.002 (one coarser grid only: no rate observed)"
    )
    assert _space_text({**ev, "grid_change": np.nan}) == "n/a"
    dt = "0.0001 = 0.1 x the smallest charted error 0.001: converged"
    assert (
        evidence_text(ev, short=True) == f"reference at t = 10: in dt, 2 dt_ref changes it by {dt}\nin space, {space}"
    )
    assert evidence_text({**ev, "dt_change": np.nan}).splitlines() == [
        "field_l2 at t = 10:",
        "  total error: reference at 2 dt_ref changes it by n/a: no completed dt-check run "
        "(check_time / check_each_grid = false, or it failed)",
        f"  total error: in space, {space}",
        "  time error on 64x64: same-grid reference at 2 dt_ref changes it by 5e-05 = 0.05 x the smallest "
        "charted error 0.001: converged",
    ]


# --- SALib through the design, against SALib called directly ------------------------------------------


def _design(kind: str, samples: int, levels: int = 4, seed: int = 0) -> dict:
    ranges = [
        {"key": "params.mu", "bounds": [1.0, 100.0], "scale": "log"},
        {"key": "params.a1", "bounds": [5.0, 20.0], "scale": "linear"},
        {"key": "vegf.slope", "bounds": [-1.0, 3.0], "scale": "linear"},
    ]
    design = {"kind": kind, "samples": samples, "levels": levels, "seed": seed, "ranges": ranges}
    rows = designs.sample(design)
    return {**design, "problem": designs.problem(design), "rows": rows.tolist()}


PROBLEM = {"num_vars": 3, "names": ["mu", "a1", "slope"], "bounds": [[0.0, 2.0], [5.0, 20.0], [-1.0, 3.0]]}


def _model(rows: np.ndarray) -> np.ndarray:
    x = np.asarray(rows, float)
    return np.sin(x[:, 0]) * x[:, 1] + 0.3 * x[:, 2] ** 2 + 0.1 * x[:, 0] * x[:, 2]


def test_the_samples_are_salibs_with_the_designs_options():
    from SALib.sample import latin, morris, sobol

    assert designs.problem(_design("lhs", 5)) == PROBLEM  # a log range: bounds in log10
    np.testing.assert_array_equal(_design("lhs", 7, seed=3)["rows"], latin.sample(PROBLEM, 7, seed=3))
    np.testing.assert_array_equal(
        _design("morris", 5, levels=6, seed=11)["rows"], morris.sample(PROBLEM, 5, num_levels=6, seed=11)
    )
    np.testing.assert_array_equal(
        _design("sobol", 8, seed=5)["rows"], sobol.sample(PROBLEM, 8, calc_second_order=False, seed=5)
    )
    assert len(_design("sobol", 8)["rows"]) == 8 * (3 + 2)  # first order only: N (k + 2) rows
    design = _design("morris", 2)
    values = designs.values(design, np.asarray(design["rows"]))
    np.testing.assert_allclose(values[:, 0], 10.0 ** np.asarray(design["rows"])[:, 0], rtol=1e-15)
    np.testing.assert_array_equal(values[:, 1:], np.asarray(design["rows"])[:, 1:])


def test_morris_indices_are_salibs_with_the_options_passed_through():
    from SALib.analyze import morris

    from angio_sweep.analysis.sensitivity import indices

    design = _design("morris", 12, levels=6, seed=2)
    rows = np.asarray(design["rows"])
    y = _model(rows)
    got = indices(design, y, conf_level=0.8, num_resamples=37, seed=9)
    direct = morris.analyze(PROBLEM, rows, y, num_levels=6, conf_level=0.8, num_resamples=37, seed=9)
    for ours, theirs in [("mu_star", "mu_star"), ("mu_star_conf", "mu_star_conf"), ("sigma", "sigma")]:
        np.testing.assert_array_equal(got[ours], np.asarray(direct[theirs]))
    np.testing.assert_array_equal(got["morris_mu"], np.asarray(direct["mu"]))
    # the options matter: another confidence level or seed gives other intervals
    assert not np.array_equal(
        indices(design, y, conf_level=0.95, num_resamples=37, seed=9)["mu_star_conf"], got["mu_star_conf"]
    )
    assert not np.array_equal(
        indices(design, y, conf_level=0.8, num_resamples=37, seed=1)["mu_star_conf"], got["mu_star_conf"]
    )


def test_sobol_indices_are_salibs_with_the_options_passed_through():
    from SALib.analyze import sobol

    from angio_sweep.analysis.sensitivity import indices

    design = _design("sobol", 64, seed=4)
    y = _model(np.asarray(design["rows"]))
    got = indices(design, y, conf_level=0.9, num_resamples=41, seed=3)
    direct = sobol.analyze(PROBLEM, y, calc_second_order=False, conf_level=0.9, num_resamples=41, seed=3)
    for key in ("S1", "S1_conf", "ST", "ST_conf"):
        np.testing.assert_array_equal(got[key], np.asarray(direct[key]))
    assert not np.array_equal(indices(design, y, conf_level=0.9, num_resamples=41, seed=4)["ST_conf"], got["ST_conf"])


def test_the_indices_defaults_are_a_95_percent_level_1000_resamples_and_seed_0():
    """Without options, indices are SALib's at conf_level 0.95, 1000 bootstrap resamples and seed 0."""
    from SALib.analyze import morris, sobol

    from angio_sweep.analysis.sensitivity import indices

    design = _design("morris", 10, levels=4, seed=2)
    rows = np.asarray(design["rows"])
    y = _model(rows)
    direct = morris.analyze(PROBLEM, rows, y, num_levels=4, conf_level=0.95, num_resamples=1000, seed=0)
    np.testing.assert_array_equal(indices(design, y)["mu_star_conf"], np.asarray(direct["mu_star_conf"]))
    design = _design("sobol", 32, seed=4)
    y = _model(np.asarray(design["rows"]))
    # SALib's Sobol estimator seeds only a truthy seed (0: numpy's global generator, other intervals at every
    # call); seed 0 here draws as every other seed does, from numpy's default_rng(seed)
    zero = np.random.default_rng(0)
    direct = sobol.analyze(PROBLEM, y, calc_second_order=False, conf_level=0.95, num_resamples=1000, seed=zero)
    got = indices(design, y)
    for key in ("S1_conf", "ST_conf"):
        np.testing.assert_array_equal(got[key], np.asarray(direct[key]))
        np.testing.assert_array_equal(indices(design, y)[key], got[key])  # reproducible


def test_a_count_of_resamples_is_an_integer_of_two_or_more():
    from angio_sweep.analysis.sensitivity import resamples_problem

    assert resamples_problem(2) is None and resamples_problem(1000) is None
    for bad in (1, 0, -5, 2.0, True, "10"):
        assert resamples_problem(bad) == (
            "--resamples (num_resamples): expected an integer >= 2 (bootstrap resamples of the confidence "
            f"intervals; default 1000), got {bad!r}"
        )


def test_a_partial_morris_design_is_salib_on_the_complete_trajectories():
    from SALib.analyze import morris

    from angio_sweep.analysis.sensitivity import _partial_morris, complete_trajectories

    design = _design("morris", 5, seed=1)
    rows = np.asarray(design["rows"])
    y = _model(rows)
    y[[1, 13]] = np.nan  # trajectories of k + 1 = 4 rows: 0 and 3 lose a sample
    np.testing.assert_array_equal(complete_trajectories(design, y), [1, 2, 4])
    used, y_used = _partial_morris(design, y)
    keep = np.r_[4:12, 16:20]
    np.testing.assert_array_equal(used["rows"], rows[keep])
    np.testing.assert_array_equal(y_used, y[keep])
    assert used["samples"] == 3
    direct = morris.analyze(PROBLEM, rows[keep], y[keep], num_levels=4, num_resamples=20, seed=0)
    from angio_sweep.analysis.sensitivity import indices

    np.testing.assert_array_equal(indices(used, y_used, num_resamples=20)["mu_star"], np.asarray(direct["mu_star"]))


# --- grids with dx != dy, and d = 1 -------------------------------------------------------------------


def _field(nx: int, ny: int, dx: float, dy: float, mask: np.ndarray) -> xr.DataArray:
    f = np.where(mask, 0.0, 1.0)
    x, y = (np.arange(nx) + 0.5) * dx, (np.arange(ny) + 0.5) * dy
    return xr.DataArray(f[None], dims=("time", "x", "y"), coords={"time": [0.0], "x": x, "y": y})


@pytest.mark.parametrize(("dx", "dy"), [(0.25, 0.5), (0.5, 0.25), (0.3, 0.3)])
def test_vessel_area_is_cells_times_dx_dy(dx, dy):
    mask = np.zeros((20, 16), bool)
    mask[3:6, 2:9] = True  # 3 x 7 cells
    assert float(vessel_area(_field(20, 16, dx, dy, mask)).item()) == pytest.approx(21 * dx * dy, rel=1e-12)


@pytest.mark.parametrize(("dx", "dy"), [(0.25, 0.5), (0.5, 0.25)])
@pytest.mark.parametrize("along", ["x", "y"])
def test_vessel_length_of_one_cell_wide_strips_on_an_anisotropic_grid(dx, dy, along):
    """A strip one cell wide and m cells long, along either axis, reads m x that axis' spacing (each end extends
    half a cell to the boundary); a diagonal chain of m cells reads (m - 1) hypot(dx, dy) plus half a pixel at
    each end along its diagonal links, sqrt((dx^2 + dy^2) / 2) a pixel."""
    m = 10
    mask = np.zeros((24, 24), bool)
    if along == "x":
        mask[5 : 5 + m, 8] = True
    else:
        mask[8, 5 : 5 + m] = True
    spacing = dx if along == "x" else dy
    assert float(vessel_length(_field(24, 24, dx, dy, mask)).item()) == pytest.approx(m * spacing, rel=1e-12)
    diag = np.zeros((24, 24), bool)
    diag[np.arange(4, 4 + m), np.arange(6, 6 + m)] = True
    expected = (m - 1) * np.hypot(dx, dy) + 2 * 0.5 * np.hypot(dx, dy) / np.sqrt(2)
    assert float(vessel_length(_field(24, 24, dx, dy, diag)).item()) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(("dx", "dy"), [(0.25, 0.5), (0.5, 0.25)])
def test_vessel_length_of_a_wide_strip_along_the_coarser_axis(dx, dy):
    """A strip 8 fine cells wide and 60 coarse cells long (length 30) reads 30 to within one coarse spacing:
    thinning cuts its ends in pixels, which are coarse along it, and a thinned end can sit a pixel off the centre
    line. (Counting the cut in the finer spacing read 28.8 and 29.0.)"""
    coarse = max(dx, dy)
    mask = np.zeros((100, 100), bool)
    across, along = slice(46, 54), slice(20, 80)
    mask[(across, along) if dx < dy else (along, across)] = True
    assert 60 * coarse == pytest.approx(30.0)
    assert float(vessel_length(_field(100, 100, dx, dy, mask)).item()) == pytest.approx(30.0, abs=coarse)


def test_field_errors_interpolate_per_axis_onto_the_coarser_grid():
    """f linear in x and y is interpolated exactly: a 2x finer grid in x only has zero error against the
    same function, and a constant offset is the error in every norm."""

    def grid(nx, ny):
        x, y = (np.arange(nx) + 0.5) * 4.0 / nx, (np.arange(ny) + 0.5) * 3.0 / ny
        return xr.DataArray(0.2 + 0.1 * x[:, None] + 0.05 * y[None], dims=("x", "y"), coords={"x": x, "y": y})

    coarse, fine = grid(8, 6), grid(16, 6)
    a, b = common_grid(fine, coarse)
    assert a.sizes == {"x": 8, "y": 6} and b.sizes == {"x": 8, "y": 6}
    np.testing.assert_allclose(a.values, b.values, rtol=0, atol=1e-14)
    rms, mx, degraded = field_errors(fine + 0.01, coarse)
    assert rms == pytest.approx(0.01, rel=1e-9) and mx == pytest.approx(0.01, rel=1e-9)
    assert degraded == pytest.approx(0.01, rel=1e-9)  # f < 0.99 everywhere here


def test_cubic_weights_are_lagranges_on_the_two_points_each_side_shifted_inwards_at_the_ends():
    from angio_sweep.analysis.errors import cubic_weights

    first, w = cubic_weights(np.array([2.5, 0.25, 6.75, 3.0]), 8)
    np.testing.assert_array_equal(first, [1, 0, 4, 2])  # midway: points 1..4; near either end: the end four
    np.testing.assert_allclose(w[0], [-1 / 16, 9 / 16, 9 / 16, -1 / 16], rtol=1e-15)
    t = 0.25  # s = 0.25 among points 0..3
    lagrange = [-(t - 1) * (t - 2) * (t - 3) / 6, t * (t - 2) * (t - 3) / 2, -t * (t - 1) * (t - 3) / 2]
    np.testing.assert_allclose(w[1], [*lagrange, t * (t - 1) * (t - 2) / 6], rtol=1e-15)
    np.testing.assert_allclose(w[2], w[1][::-1], rtol=1e-15)  # s = 6.75 of 8: the mirror image
    np.testing.assert_allclose(w[3], [0.0, 1.0, 0.0, 0.0], atol=1e-15)  # on a point: that point


@pytest.mark.parametrize(("fine", "coarse"), [((24, 6), (8, 6)), ((8, 12), (8, 6)), ((16, 18), (8, 6))])
def test_a_cubic_is_interpolated_exactly_per_axis_onto_the_coarser_grid(fine, coarse):
    """A cubic in x and y (dx != dy, the finer grid finer by another factor per axis) is reproduced exactly on the
    coarser grid's centres; a linear interpolant would miss it by O(dx^2)."""

    def grid(nx, ny):
        x, y = (np.arange(nx) + 0.5) * 4.0 / nx, (np.arange(ny) + 0.5) * 3.0 / ny
        x, y = x[:, None], y[None]
        f = 0.3 + 0.02 * x**3 - 0.1 * x * y**2 + 0.05 * y**3
        x, y = x[:, 0], y[0]
        return xr.DataArray(f, dims=("x", "y"), coords={"x": x, "y": y})

    a, b = common_grid(grid(*fine), grid(*coarse))
    assert a.sizes == b.sizes == {"x": 8, "y": 6}
    np.testing.assert_allclose(a.values, b.values, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(a["x"].values, b["x"].values)


def test_grids_of_one_size_but_other_centres_are_interpolated_not_taken_as_one():
    """Two grids of 8 points whose centres differ by a quarter cell: b is interpolated onto a's centres (a linear
    f exactly, the ends extrapolated by the end stencils), so the error of f against itself is zero."""
    x = np.arange(8) + 0.5

    def line(centres):
        return xr.DataArray(
            2.0 * centres[:, None] + 0.0 * np.arange(3)[None],
            dims=("x", "y"),
            coords={"x": centres, "y": [0.5, 1.5, 2.5]},
        )

    rms, mx, _ = field_errors(line(x), line(x + 0.25))
    assert rms == pytest.approx(0.0, abs=1e-12) and mx == pytest.approx(0.0, abs=1e-12)
    same = common_grid(line(x), line(x + 1e-13))[1]  # within 1e-12: the same grid, its coordinates a's
    np.testing.assert_array_equal(same["x"].values, x)
    np.testing.assert_array_equal(same.values, line(x + 1e-13).values)


def test_interpolation_is_cubic_from_four_even_points_else_linear():
    from angio_sweep.analysis.errors import cubic_along

    def line(x):
        return xr.DataArray(x**3, dims="x", coords={"x": x})

    at = np.array([0.5, 1.25, 2.5])
    np.testing.assert_allclose(cubic_along(line(np.arange(4.0)), "x", at).values, at**3, rtol=1e-14)
    inside = at[:2]
    three = cubic_along(line(np.arange(3.0)), "x", inside).values  # three points: linear between them
    np.testing.assert_allclose(three, np.interp(inside, np.arange(3.0), np.arange(3.0) ** 3), rtol=1e-14)
    uneven = np.array([0.0, 1.0, 2.0, 3.001])  # 4 points, not evenly spaced (to 1e-9): linear
    got = cubic_along(line(uneven), "x", at).values
    np.testing.assert_allclose(got, np.interp(at, uneven, uneven**3), rtol=1e-14)


def test_the_degraded_region_is_where_the_reference_is_below_0_99():
    x = (np.arange(4) + 0.5) * 0.25

    def f(values):
        return xr.DataArray(np.asarray(values, float)[:, None], dims=("x", "y"), coords={"x": x, "y": [0.5]})

    ref = f([0.5, 0.99, 0.989, 1.0])  # degraded: 0.5 and 0.989 (0.99 itself is not)
    rms, mx, degraded = field_errors(ref + np.array([0.1, 0.2, 0.3, 0.4])[:, None], ref)
    assert rms == pytest.approx(np.sqrt((0.01 + 0.04 + 0.09 + 0.16) / 4), rel=1e-12)
    assert mx == pytest.approx(0.4, rel=1e-12)
    assert degraded == pytest.approx(np.sqrt((0.01 + 0.09) / 2), rel=1e-12)
    assert np.isnan(field_errors(ref, f([1.0, 0.995, 0.99, 1.0]))[2])  # no degraded node: NaN
    assert all(np.isnan(field_errors(None, ref))) and all(np.isnan(field_errors(ref, None)))
    assert all(np.isnan(field_errors(ref * np.nan, ref)))


def test_d_1_metrics_and_errors():
    mask = np.zeros(30, bool)
    mask[4:11] = True
    x = (np.arange(30) + 0.5) * 0.4
    f = xr.DataArray(np.where(mask, 0.0, 1.0)[None], dims=("time", "x"), coords={"time": [0.0], "x": x})
    area = vessel_area(f)
    assert float(area.item()) == pytest.approx(7 * 0.4, rel=1e-12) and area.attrs["units"] == "length unit^1"
    # cells on a line: the RMS of the displacement is the RMS over cells of |dx_i|
    position = xr.DataArray(np.array([[1.0], [2.0], [4.0]]), dims=("cell", "axis"))
    moved = position + np.array([[0.3], [-0.4], [0.0]])
    assert cells_rms(moved, position) == pytest.approx(np.sqrt((0.09 + 0.16) / 3), rel=1e-12)


# --- the design's parsing and records, to the value (survivors of the mutation run) ------------------


def _section(kind="lhs", samples=4, bounds=(0.0, 2.0), **extra):
    return {"design": kind, "samples": samples, "ranges": [{"key": "params.a1", "bounds": list(bounds)}], **extra}


@pytest.mark.parametrize("bounds", [(True, 2.0), (0.0, False), (float("nan"), 1.0), (0.0, float("inf"))])
def test_a_bound_that_is_no_finite_number_is_refused(bounds):
    from angio_sweep.config.errors import ConfigError

    with pytest.raises(ConfigError, match="two finite numbers"):
        designs.parse_design(_section(bounds=bounds))


@pytest.mark.parametrize(("kind", "least"), [("lhs", 2), ("morris", 1), ("sobol", 1)])
def test_the_least_number_of_samples_per_design(kind, least):
    from angio_sweep.config.errors import ConfigError

    assert designs.parse_design(_section(kind, least))["samples"] == least
    with pytest.raises(ConfigError, match=rf"'sweep.samples': expected an integer >= {least}, got {least - 1}"):
        designs.parse_design(_section(kind, least - 1))


def test_values_leave_the_sampled_rows_as_they_were():
    """The manifest keeps the rows in the sampled scale (log10 for a log range): turning them into values
    must not change them in place."""
    design = _design("morris", 2)
    rows = np.asarray(design["rows"], float)
    kept = rows.copy()
    designs.values(design, rows)
    np.testing.assert_array_equal(rows, kept)


def test_the_design_in_words():
    record = _design("morris", 3)
    assert designs.design_text(record) == (
        "morris, 3 trajectories over mu (log 1..100), a1 (5..20), slope (-1..3): 12 runs"
    )
    assert designs.design_text(_design("sobol", 4)).endswith(
        "4 base samples over mu (log 1..100), a1 (5..20), slope (-1..3): 20 runs"
    )


# --- the work-precision table's selections and failure kinds -------------------------------------------


@pytest.mark.parametrize(
    ("status", "reason", "kind"),
    [
        ("completed", "anything", ""),
        ("failed", "BudgetExceeded: budget of 5 s exceeded at step 3 (non-finite)", "budget"),
        ("failed", "non-finite f", "non-finite"),
        ("failed", "f = 1.2 outside [-0.1, 1.1]", "band"),
        ("failed", "energy 3.1 grew past 2", "energy"),
        ("failed", "energy 3.1", "error"),
        ("failed", "it grew past 2", "error"),
        ("failed", "conjugate gradients did not reach rtol 1e-08 in 500 iterations", "no convergence"),
        ("failed", "Newton did not converge", "no convergence"),
        ("failed", "", "error"),
        ("missing", None, "error"),
    ],
)
def test_a_failure_kind_is_read_from_the_detectors_wording(status, reason, kind):
    from angio_sweep.analysis.workprecision.table import failure_kind

    assert failure_kind(status, reason) == kind


def test_rows_charted_and_values_at_the_nearest_saved_time():
    from angio_sweep.analysis.workprecision.table import charted_total, rows_where, value_at

    table, _ = _study_table(2.0, c=3.0, dt_change=1e-5)
    table["points"].values[5] = 1000  # a method on the reference's own grid: no total error charted
    np.testing.assert_array_equal(rows_where(table, role="method"), [4, 5])
    np.testing.assert_array_equal(rows_where(table, role="method", grid="g1"), [4])
    np.testing.assert_array_equal(rows_where(table, grid="nowhere"), [])
    np.testing.assert_array_equal(charted_total(table), [4])
    values = table["field_l2"].values
    np.testing.assert_array_equal(value_at(table, "field_l2", [2, 3], 1.4), values[[2, 3], 0])  # 1.4: nearer 1
    np.testing.assert_array_equal(value_at(table, "field_l2", [2, 3], 1.6), values[[2, 3], 1])


# --- the stability map's explicit Euler limit, in closed form -------------------------------------------


def _euler(spacing, D, M, mu):
    """2 / (M D rho^2 + 2 M rho + mu), rho = 4 sum 1/dx_a^2: explicit Euler's field dt limit at H = 1."""
    rho = 4.0 * sum(1.0 / h**2 for h in spacing)
    return 2.0 / (M * D * rho**2 + 2.0 * M * rho + mu)


@pytest.mark.parametrize("spacing", [[0.1, 0.25], [0.25, 0.1], [0.1]])
def test_the_euler_limit_of_a_grid_with_dx_ne_dy_and_in_d_1(spacing):
    from types import SimpleNamespace

    from angio_sweep.analysis.stability import euler_limit

    config = SimpleNamespace(
        params=SimpleNamespace(D=1.5, M=2.0, mu=10.0), grid=SimpleNamespace(spacing=spacing), dim=len(spacing)
    )
    assert euler_limit(config) == pytest.approx(_euler(spacing, 1.5, 2.0, 10.0), rel=1e-12)
    # at another spacing, the same on every axis of the config's dimension
    assert euler_limit(config, dx=0.2) == pytest.approx(_euler([0.2] * len(spacing), 1.5, 2.0, 10.0), rel=1e-12)


def test_the_limit_curve_is_the_euler_limit_per_spacing_in_2_d_unless_told():
    from angio_sweep.analysis.stability import limit_curve

    dx = [0.05, 0.1, 0.2]
    np.testing.assert_allclose(
        limit_curve(dx, 1.0, 2.0, 10.0), [_euler([h, h], 1.0, 2.0, 10.0) for h in dx], rtol=1e-12
    )
    np.testing.assert_allclose(
        limit_curve(dx, 1.0, 2.0, 10.0, dim=1), [_euler([h], 1.0, 2.0, 10.0) for h in dx], rtol=1e-12
    )
    rk = limit_curve(dx, 1.0, 2.0, 10.0, solver="runge-kutta") / limit_curve(dx, 1.0, 2.0, 10.0)
    np.testing.assert_allclose(rk, 2.785 / 2.0, rtol=1e-12)  # RK4 reaches 2.785 on the negative real axis


def test_a_scalar_is_read_at_a_saved_time_to_a_relative_1e_6_and_refused_elsewhere():
    from angio_sweep.analysis.scalars import value_at

    da = xr.DataArray([1.0, 2.0, 3.0], dims="cell_time", coords={"cell_time": [0.0, 0.002, 4.0]})
    assert value_at(da, 0.002 + 0.9e-6) == 2.0  # within 1e-6 (absolute below t = 1)
    assert value_at(da, 4.0 * (1 + 0.9e-6)) == 3.0  # within 1e-6 x t above it
    assert value_at(da, 0.0) == 1.0
    for t in (0.002 + 1.1e-6, 4.0 * (1 + 1.1e-6), 1.0):
        with pytest.raises(ValueError, match=rf"^no snapshot at t = {t:g} \(saved times from 0 to 4\)$"):
            value_at(da, t)


def test_compute_times_are_the_elapsed_at_each_saved_time_and_grid_references_pair_with_their_checks():
    from types import SimpleNamespace

    from angio_sweep.analysis.workprecision.build import _compute_times, _grid_references

    ds = xr.Dataset({"elapsed": ("time", [0.0, 2.0, 5.0])}, coords={"time": [0.0, 0.5, 3.0]})
    got = _compute_times(ds, [0.5, 3.0 * (1 + 0.9e-9), 3.0 * (1 + 1.1e-9), 0.7, 0.0])
    np.testing.assert_array_equal(got, [2.0, 5.0, np.nan, np.nan, 0.0])  # to a relative 1e-9 of the time
    assert np.isnan(_compute_times(None, [0.5])).all() and np.isnan(_compute_times(ds[["time"]], [0.5])).all()

    def run(role, shape):
        return SimpleNamespace(role=role, shape=shape)

    runs = [
        run("reference", (8,)),
        run("reference-dt-check", (8,)),
        run("method", (4,)),
        run("grid-reference", (4,)),
        run("grid-reference-dt-check", (2,)),  # a check without its reference: left out
        run("grid-reference", (6,)),
    ]
    refs = _grid_references(runs)
    assert refs == {(8,): (runs[0], runs[1]), (4,): (runs[3], None), (6,): (runs[5], None)}


# --- the work-precision front and the cost at an error, in closed form ----------------------------------


def test_the_front_keeps_the_points_that_no_cheaper_point_beats():
    from angio_sweep.analysis.workprecision.suggest import pareto_front

    cost = [3.0, 1.0, 2.0, 4.0, 5.0, np.nan, 6.0, 2.0, 0.0, 7.0]
    error = [0.5, 1.0, 0.8, 0.5, 0.1, 0.01, 0.0, 0.9, 0.001, np.inf]
    # left out: NaN cost, zero error, zero cost, infinite error; (2, 0.9) and (4, 0.5) are beaten by cheaper points
    np.testing.assert_array_equal(pareto_front(cost, error), [1, 2, 0, 4])
    assert pareto_front([], []).size == 0


def test_the_cost_at_an_error_interpolates_the_front_in_log_log():
    from angio_sweep.analysis.workprecision.suggest import has_time, time_at_error

    cost, error = [1.0, 100.0, 1000.0], [1e-1, 1e-3, 1e-4]
    assert time_at_error(cost, error, 1e-2) == (pytest.approx(10.0, rel=1e-12), "")  # halfway in log: sqrt(1 x 100)
    assert time_at_error(cost, error, 10**-3.5) == (pytest.approx(10**2.5, rel=1e-12), "")
    assert time_at_error(cost, error, 1e-3) == (pytest.approx(100.0, rel=1e-12), "")  # on a point
    assert time_at_error(cost, error, 1e-1) == (1.0, "<=")  # the cheapest point already reaches it
    assert time_at_error(cost, error, 0.5) == (1.0, "<=")
    reached, flag = time_at_error(cost, error, 1e-5)
    assert np.isnan(reached) and flag == "not reached"
    reached, flag = time_at_error([np.nan], [1.0], 1.0)
    assert np.isnan(reached) and flag == "not reached"
    table = xr.Dataset(coords={"time": [0.5, 10.0]})
    assert has_time(table, 10.0 * (1 + 0.9e-9)) and has_time(table, 0.5 + 0.9e-9)
    assert not has_time(table, 10.0 * (1 + 1.1e-9)) and not has_time(table, 0.5 + 1.1e-9)


def test_a_table_as_one_line_per_row_and_time_written_and_read_back_by_its_format(tmp_path):
    from angio_sweep.analysis.workprecision.table import read_table_file, to_frame, write_table_files

    table = xr.Dataset(
        {
            "grid": ("row", np.array(["8x8", "16x16"], dtype=object)),
            "dx": ("row", [0.5, 0.25]),
            "field_l2": (("row", "time"), [[1.0, 2.0], [3.0, 4.0]]),
        },
        coords={"row": [0, 1], "time": [0.5, 1.0]},
        attrs={"format": "a table 1"},
    )
    frame = to_frame(table)
    assert list(frame.columns) == ["row", "grid", "dx", "time", "field_l2"]
    assert frame.values.tolist() == [
        [0, "8x8", 0.5, 0.5, 1.0],
        [0, "8x8", 0.5, 1.0, 2.0],
        [1, "16x16", 0.25, 0.5, 3.0],
        [1, "16x16", 0.25, 1.0, 4.0],
    ]
    nc, csv = write_table_files(table, tmp_path, "t.nc", "t.csv", to_frame)
    assert (nc, csv) == (tmp_path / "t.nc", tmp_path / "t.csv")
    assert csv.read_text().splitlines()[:2] == ["row,grid,dx,time,field_l2", "0,8x8,0.5,0.5,1.0"]
    np.testing.assert_array_equal(read_table_file(nc, "a table 1", "test")["field_l2"].values, [[1, 2], [3, 4]])
    with pytest.raises(ValueError, match=r"t.nc: not a test table of this version \(format 'a table 1'\)$"):
        read_table_file(nc, "a table 2", "test")


def test_table_columns_are_labelled_in_the_run_files_scheme():
    """A model unit goes into the long_name and model_units (no CF units: the model is nondimensional); seconds
    keep units = "s"; "1" is no unit; an unknown column is named by its name; a given long_name is kept."""
    from angio_sweep.analysis.labels import label_table

    table = xr.Dataset(
        {
            "dt": ("row", [1.0]),
            "wall_time": ("row", [2.0]),
            "my_col": ("row", [3.0]),
            "points": ("row", [4]),
            "err": ("row", [1.0], {"units": "1", "long_name": "an error"}),
            "len": ("row", [1.0], {"units": "length unit"}),
            "given": ("row", [1.0], {"long_name": "given [time unit]", "units": "time unit"}),
            "cpu": ("row", [1.0], {"units": "s", "long_name": "own"}),
        },
        coords={"row": [0]},
    )
    assert label_table(table) is table
    assert {k: v.attrs for k, v in table.variables.items()} == {
        "dt": {"long_name": "time step [time unit]", "model_units": "time unit"},
        "wall_time": {"units": "s", "long_name": "wall-clock time of the run, set-up and compilation included"},
        "my_col": {"long_name": "my col"},
        "points": {"long_name": "grid points"},
        "err": {"long_name": "an error"},
        "len": {"long_name": "len [length unit]", "model_units": "length unit"},
        "given": {"long_name": "given [time unit]", "model_units": "time unit"},
        "cpu": {"long_name": "own", "units": "s"},
        "row": {"long_name": "row of the table (a run of the study)"},
    }


def test_a_snapshot_is_taken_within_1e_9_of_its_time_and_only_if_finite():
    from angio_sweep.analysis.errors import snapshot_f

    f = np.arange(6.0).reshape(3, 2)
    ds = xr.Dataset({"f": (("time", "x"), f)}, coords={"time": [1e-9, 2.0, 5.0], "x": [0.25, 0.75]})
    np.testing.assert_array_equal(snapshot_f(ds, 0.0).values, [0.0, 1.0])  # 1e-9 away: the bound itself, taken
    assert snapshot_f(ds, -1e-10) is None  # 1.1e-9 away
    np.testing.assert_array_equal(snapshot_f(ds, 5.0 * (1 + 0.9e-9)).values, [4.0, 5.0])  # relative above t = 1
    assert snapshot_f(ds, 5.0 * (1 + 1.1e-9)) is None and snapshot_f(ds, 3.0) is None
    ds["f"].values[1, 0] = np.nan
    assert snapshot_f(ds, 2.0) is None  # a frame with a NaN: not a snapshot to measure
    assert snapshot_f(ds.isel(time=slice(0, 0)), 2.0) is None
