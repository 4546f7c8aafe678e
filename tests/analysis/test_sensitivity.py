"""Sampling designs end to end: reproducible designs, clean errors, and SALib's indices through the runner.

A test-only fake model (``simulate.run`` replaced) makes each run's output an
analytic function of its sampled parameters, so the indices have exact or
known values: a linear function's Morris mu* is |coefficient| x range with
sigma = 0 exactly; the Ishigami function's Sobol indices are known in closed form.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
import xarray as xr

from angio_sweep.analysis import sensitivity
from angio_sweep.api import open_sweep
from angio_sweep.config.errors import ConfigError
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.runner import SweepOptions, run_sweep

HEAD = """
[experiment]
name = "design"
scene = "tumour"
seed = 3
[grid]
shape = [16, 16]
[time]
t_end = 0.004
"""


def write(tmp_path, sweep: str, name: str = "design.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(HEAD + sweep))
    return path


MORRIS = """
[sweep]
design = "morris"
samples = 6
[[sweep.ranges]]
key = "params.a1"
bounds = [0.0, 2.0]
[[sweep.ranges]]
key = "params.a2"
bounds = [0.0, 10.0]
[[sweep.ranges]]
key = "params.a3"
bounds = [1.0, 3.0]
"""


def fake_model(function):
    """A ``simulate.run`` stand-in whose 'mass' is ``function(a1, a2, a3)`` at every snapshot."""

    def run(config, progress=None):
        n = config.time.steps
        for step in range(n):
            if progress is not None:
                progress(step, n)
        p = config.params
        y = float(function(p.a1, p.a2, p.a3))
        ds = xr.Dataset(
            {"mass": ("time", [y, y]), "step": ("time", np.array([0, n]))}, coords={"time": [0.0, config.time.t_end]}
        )
        ds.attrs.update(
            status="completed", config_json=config.to_json(), wall_time=0.0, steps_taken=n, name=config.name
        )
        return ds

    return run


def run_design(path, out, monkeypatch, function):
    monkeypatch.setattr("angio_sweep.simulation.simulate.run", fake_model(function))
    return run_sweep(load_experiment(path), SweepOptions(out_dir=out, mode="serial", quiet=True))


def test_a_design_reproduces_with_its_seed_and_changes_with_another(tmp_path):
    first = load_experiment(write(tmp_path, MORRIS)).sweep
    again = load_experiment(write(tmp_path, MORRIS, "again.toml")).sweep
    other = load_experiment(
        write(tmp_path, MORRIS.replace('design = "morris"', 'design = "morris"\nseed = 9'), "other.toml")
    ).sweep
    assert first.design["rows"] == again.design["rows"]
    assert [r.run_id for r in first.runs] == [r.run_id for r in again.runs]
    assert first.design["rows"] != other.design["rows"]
    assert len(first.runs) == 6 * (3 + 1) and first.dims == ("sample",)
    assert set(first.coordinates) == {"a1", "a2", "a3"}
    assert all(r.config.seed == 3 for r in first.runs)  # common random numbers: one seed for every sample


def test_a_log_range_samples_in_log_space_and_defaults_come_from_the_parameter_table(tmp_path):
    text = """
[sweep]
design = "lhs"
samples = 40
[[sweep.ranges]]
key = "params.mu"
scale = "log"
"""
    sweep = load_experiment(write(tmp_path, text)).sweep
    mu = np.array(sweep.coordinates["mu"])
    assert mu.min() >= 1.0 and mu.max() <= 100.0  # the table's sampling range of mu
    # Latin hypercube in log10(mu): exactly one sample in each of the 40 equal log strata
    strata = np.floor(np.log10(mu) / 2 * 40).astype(int)
    assert sorted(strata.tolist()) == list(range(40))


@pytest.mark.parametrize(
    ("sweep", "expected"),
    [
        ('[sweep]\ndesign = "morris"\nsamples = 4\n', "'sweep.ranges': expected at least one [[sweep.ranges]]"),
        (
            '[sweep]\ndesign = "morriss"\nsamples = 4\n[[sweep.ranges]]\nkey = "params.mu"\n',
            "'sweep.design': expected one of lhs, morris, sobol, got 'morriss'",
        ),
        (
            '[sweep]\ndesign = "morris"\nsamples = 0\n[[sweep.ranges]]\nkey = "params.mu"\n',
            "'sweep.samples': expected an integer >= 1, got 0",
        ),
        ('[sweep]\ndesign = "morris"\nsamples = 4\n[[sweep.ranges]]\nkey = "params.muu"\n', "did you mean 'mu'?"),
        (
            '[sweep]\ndesign = "morris"\nsamples = 4\n[[sweep.ranges]]\nkey = "params.mu"\nbounds = [5.0, 1.0]\n',
            "'sweep.ranges[0].bounds': expected low < high, got [5.0, 1.0]",
        ),
        (
            '[sweep]\ndesign = "morris"\nsamples = 4\n[[sweep.ranges]]\nkey = "params.mu"\nbounds = [0.0, 1.0]\n'
            'scale = "log"\n',
            "a log scale needs low > 0",
        ),
        (
            '[sweep]\ndesign = "morris"\nsamples = 4\n[[sweep.ranges]]\nkey = "vegf.amplitude"\n',
            "'sweep.ranges[0].bounds' is required for 'vegf.amplitude'",
        ),
        ('[sweep]\ndesign = "sobol"\nsamples = 6\n[[sweep.ranges]]\nkey = "params.mu"\n', "wants a power of 2"),
        (
            '[sweep]\ndesign = "morris"\nsamples = 4\nreplicates = 2\n[[sweep.ranges]]\nkey = "params.mu"\n',
            "unknown key 'sweep.replicates'",
        ),
        (
            '[sweep]\ndesign = "morris"\nsamples = 4\n[[sweep.ranges]]\nkey = "params.mu"\n[[sweep.ranges]]\n'
            'key = "params.mu"\n',
            "conflicts with 'params.mu'",
        ),
        (
            '[sweep]\ndesign = "lhs"\nsamples = 4\n[[sweep.ranges]]\nkey = "params.alpha"\nbounds = [0.5, 2.0]\n',
            "'params.alpha': expected a number in [0, 1]",
        ),
    ],
)
def test_bad_designs_are_clean_errors_naming_the_file_and_key(tmp_path, sweep, expected):
    path = write(tmp_path, sweep)
    with pytest.raises(ConfigError) as err:
        load_experiment(path)
    assert str(err.value).startswith(str(path)) and expected in str(err.value), str(err.value)


def test_morris_through_the_pipeline_gives_exact_effects_of_a_linear_model(tmp_path, monkeypatch):
    """y = 3 a1 - a2 + 0 a3: every elementary effect is exact, so mu* = |c| (hi - lo) and sigma = 0."""
    path = write(tmp_path, MORRIS)
    result = run_design(path, tmp_path / "out", monkeypatch, lambda a1, a2, a3: 3 * a1 - a2)
    assert {o.status for o in result.outcomes} == {"completed"}
    ds = open_sweep(tmp_path / "out")
    assert ds.sizes["sample"] == 24 and {"a1", "a2", "a3"} <= set(ds.coords)
    np.testing.assert_allclose(ds["mass"].isel(time=-1), 3 * ds["a1"] - ds["a2"], rtol=1e-12)
    table = sensitivity.analyse(tmp_path / "out", metrics=["mass"])
    mu_star = table["mu_star"].sel(metric="mass").isel(time=0)
    np.testing.assert_allclose(mu_star.sel(parameter=["a1", "a2", "a3"]), [3 * 2.0, 1 * 10.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(table["sigma"].sel(metric="mass").isel(time=0), 0.0, atol=1e-9)
    np.testing.assert_allclose(table["morris_mu"].sel(metric="mass", parameter="a2").isel(time=0), -10.0, atol=1e-9)
    assert "mu" not in table.variables  # the Morris mean is not named like the parameter mu
    sensitivity.write(table, tmp_path / "out")
    assert (tmp_path / "out" / "analysis" / "sensitivity.nc").is_file()
    old = table.rename_vars({"morris_mu": "mu"})  # a table written before the rename reads the same
    xr.testing.assert_identical(sensitivity.upgrade(old), table)


def test_a_partial_morris_design_uses_its_complete_trajectories(tmp_path, monkeypatch, capsys):
    """Runs missing from 2 of 6 trajectories: the other 4 are a Morris design of their own (exact for a linear
    model); without --partial there are no indices, and the command says how to get them."""
    from angio_sweep.cli import main as cli
    from angio_sweep.sweep.folder import read_manifest
    from angio_sweep.sweep.runfile import run_path

    out = tmp_path / "out"
    run_design(write(tmp_path, MORRIS), out, monkeypatch, lambda a1, a2, a3: 3 * a1 - a2)
    ids = [r["run_id"] for r in sorted(read_manifest(out)["runs"], key=lambda r: r["index"])]
    for sample in (1, 9):  # in trajectories 0 and 2 (4 samples each: k + 1 = 4)
        run_path(out, ids[sample]).unlink()
    # a point that two trajectories share is one run: its deletion takes a sample from each
    missing = [i for i, rid in enumerate(ids) if rid in (ids[1], ids[9])]
    complete = 6 - len({i // 4 for i in missing})
    assert complete >= 2
    whole = sensitivity.analyse(out, metrics=["mass"])
    assert np.isnan(whole["mu_star"]).all() and int(whole["n_failed"].sum()) == len(missing)
    assert int(whole["n_trajectories"].sum()) == 0
    table = sensitivity.analyse(out, metrics=["mass"], partial=True).sel(metric="mass").isel(time=0)
    assert int(table["n_trajectories"]) == complete
    np.testing.assert_allclose(table["mu_star"].sel(parameter=["a1", "a2", "a3"]), [6.0, 10.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(table["sigma"], 0.0, atol=1e-9)
    assert cli.main(["sensitivity", str(out), "--metric", "mass"]) == 0
    assert (
        f"no indices ({len(missing)} runs without a value; --partial uses the complete trajectories)"
        in capsys.readouterr().out
    )
    assert cli.main(["sensitivity", str(out), "--metric", "mass", "--partial"]) == 0
    assert (
        f"mass at t = 0.004, by mu_star ({complete} of 6 trajectories): a2 10 +- 0, a1 6 +- 0"
        in capsys.readouterr().out
    )

    # two complete trajectories are the fewest that give indices; one gives none
    def complete_now():
        return [t for t in range(6) if all(run_path(out, rid).is_file() for rid in ids[4 * t : 4 * t + 4])]

    for keep in (2, 1):
        kept_trajectories = complete_now()[:keep]
        kept = {rid for t in kept_trajectories for rid in ids[4 * t : 4 * t + 4]}
        for t in set(range(6)) - set(kept_trajectories):
            gone = next((rid for rid in ids[4 * t : 4 * t + 4] if rid not in kept), None)
            if gone is not None and run_path(out, gone).is_file():
                run_path(out, gone).unlink()
        assert complete_now() == kept_trajectories and len(kept_trajectories) == keep
        table = sensitivity.analyse(out, metrics=["mass"], partial=True).sel(metric="mass").isel(time=0)
        assert int(table["n_trajectories"]) == (keep if keep >= 2 else 0)
        assert np.isfinite(table["mu_star"]).all() == (keep >= 2)


def test_a_run_written_after_the_metrics_cache_gets_its_own_metrics(tmp_path, monkeypatch):
    """A design still running: the folder's metrics cache predates the last runs; they are measured alone,
    not looked up (a KeyError on the 'run' index before)."""
    from angio_sweep.analysis import metrics as metric_defs

    out = tmp_path / "out"
    run_design(write(tmp_path, MORRIS), out, monkeypatch, lambda a1, a2, a3: 3 * a1 - a2)
    stems = sorted(p.stem for p in out.glob("*.nc"))
    stale = xr.Dataset(
        {"score": (("run", "time"), np.zeros((len(stems) - 1, 2)))}, coords={"run": stems[:-1], "time": [0.0, 0.004]}
    )
    monkeypatch.setattr(metric_defs, "cached_metrics", lambda folder, threshold=0.5: stale)
    monkeypatch.setattr(
        metric_defs,
        "compute_metrics",
        lambda ds, threshold=0.5: xr.Dataset(
            {"score": ("time", np.ones(ds.sizes["time"]))}, coords={"time": ds["time"]}
        ),
    )
    monkeypatch.setattr(sensitivity, "check_names", lambda names, variables: None)
    from angio_sweep.sweep.folder import read_manifest

    values = sensitivity.sample_values(out, ["score"], [0.004]).sel(metric="score").isel(time=0).values
    ids = [r["run_id"] for r in sorted(read_manifest(out)["runs"], key=lambda r: r["index"])]
    np.testing.assert_array_equal(values, [1.0 if rid == stems[-1] else 0.0 for rid in ids])


def test_a_design_without_an_estimator_says_so(tmp_path, monkeypatch):
    path = write(tmp_path, MORRIS.replace('design = "morris"', 'design = "lhs"'))
    run_design(path, tmp_path / "out", monkeypatch, lambda a1, a2, a3: a1)
    with pytest.raises(ValueError, match="Latin hypercube samples explore"):
        sensitivity.analyse(tmp_path / "out", metrics=["mass"])


ISHIGAMI = """
[sweep]
design = "sobol"
samples = 128
[[sweep.ranges]]
key = "params.a1"
bounds = [0.0, 6.283185307179586]
[[sweep.ranges]]
key = "params.a2"
bounds = [0.0, 6.283185307179586]
[[sweep.ranges]]
key = "params.a3"
bounds = [0.0, 6.283185307179586]
"""


def ishigami(a1, a2, a3, a=7.0, b=0.1):
    x1, x2, x3 = a1 - math.pi, a2 - math.pi, a3 - math.pi  # sampled on [0, 2 pi]: the function's [-pi, pi]
    return math.sin(x1) + a * math.sin(x2) ** 2 + b * x3**4 * math.sin(x1)


def ishigami_indices(a=7.0, b=0.1):
    """The closed-form first- and total-order indices of the Ishigami function."""
    pi = math.pi
    v1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * pi**8 * 8 / 225
    var = v1 + v2 + v13
    return np.array([v1, v2, 0.0]) / var, np.array([v1 + v13, v2, v13]) / var


@pytest.mark.slow
def test_sobol_indices_of_the_ishigami_function_through_the_pipeline(tmp_path, monkeypatch):
    path = write(tmp_path, ISHIGAMI)
    result = run_design(path, tmp_path / "out", monkeypatch, ishigami)
    assert len(result.outcomes) == 128 * (3 + 2)
    table = sensitivity.analyse(tmp_path / "out", metrics=["mass"], num_resamples=500).sel(metric="mass").isel(time=0)
    s1, st = ishigami_indices()
    # the bootstrap half-widths are 1.96 standard errors: 3 of them leave a false failure below 1e-8 per index
    for name, exact in (("S1", s1), ("ST", st)):
        error = np.abs(table[name].values - exact)
        assert np.all(error <= 3 * table[f"{name}_conf"].values + 1e-3), (name, table[name].values, exact)
    # the defaults passed on: a 95 % level and seed 0, with the resamples asked for
    from angio_sweep.sweep.folder import read_manifest

    assert (table.attrs["conf_level"], table.attrs["num_resamples"]) == (0.95, 500)
    design = read_manifest(tmp_path / "out")["design"]
    direct = sensitivity.indices(design, table["value"].values, conf_level=0.95, num_resamples=500, seed=0)
    for name in ("S1", "S1_conf", "ST", "ST_conf"):
        np.testing.assert_array_equal(table[name].values, direct[name])


def test_a_small_sobol_design_is_analysed_at_its_last_time_with_the_default_options(tmp_path, monkeypatch):
    """Three snapshots per run (mass y / 4, y / 2, y): without times, the last one; the defaults passed to SALib
    (95 %, 1000 resamples, seed 0); no Morris trajectory count; partial analysis refused for Sobol."""
    from angio_sweep.sweep.folder import read_manifest

    def three_snapshots(config, progress=None):
        ds = fake_model(lambda a1, a2, a3: 3 * a1 - a2 + a1 * a3)(config, progress)
        y, t_end = float(ds["mass"].values[-1]), config.time.t_end
        out = xr.Dataset(
            {"mass": ("time", [y / 4, y / 2, y]), "step": ("time", [0, 1, config.time.steps])},
            coords={"time": [0.0, t_end / 2, t_end]},
        )
        return out.assign_attrs(ds.attrs)

    out = tmp_path / "out"
    monkeypatch.setattr("angio_sweep.simulation.simulate.run", three_snapshots)
    sobol = MORRIS.replace('design = "morris"', 'design = "sobol"').replace("samples = 6", "samples = 4")  # 20 runs
    run_sweep(load_experiment(write(tmp_path, sobol)), SweepOptions(out_dir=out, mode="serial", quiet=True))
    table = sensitivity.analyse(out, metrics=["mass"])
    assert table["time"].values.tolist() == [0.004]
    assert (table.attrs["conf_level"], table.attrs["num_resamples"]) == (0.95, 1000)
    assert "n_trajectories" not in table
    assert table["sample"].attrs["long_name"] == "sample of the design"
    design = read_manifest(out)["design"]
    y = table["value"].sel(metric="mass").isel(time=0).values
    rows = np.asarray(design["rows"])
    np.testing.assert_allclose(y, 3 * rows[:, 0] - rows[:, 1] + rows[:, 0] * rows[:, 2], rtol=1e-12)
    direct = sensitivity.indices(design, y, conf_level=0.95, num_resamples=1000, seed=0)
    for name in ("S1", "S1_conf", "ST", "ST_conf"):
        np.testing.assert_array_equal(table[name].sel(metric="mass").isel(time=0).values, direct[name])
    with pytest.raises(ValueError, match="partial analysis is for Morris designs"):
        sensitivity.analyse(out, metrics=["mass"], partial=True)
    # a metric of the field is read from the folder's metrics cache, at the vessel threshold 0.5 unless told
    ids = [r["run_id"] for r in sorted(read_manifest(out)["runs"], key=lambda r: r["index"])]
    asked = []

    def cache(folder, threshold):
        asked.append(threshold)
        area = np.arange(3.0 * len(ids)).reshape(len(ids), 3)
        return xr.Dataset({"vessel_area": (("run", "time"), area)}, coords={"run": ids, "time": [0.0, 0.002, 0.004]})

    monkeypatch.setattr(sensitivity.metric_defs, "cached_metrics", cache)
    values = sensitivity.sample_values(out, ["vessel_area"], [0.004]).sel(metric="vessel_area").isel(time=0)
    np.testing.assert_array_equal(values.values, 3.0 * np.arange(len(ids)) + 2.0)
    assert asked == [0.5]


def test_a_metric_with_dims_left_names_them():
    position = xr.DataArray(
        np.zeros((2, 3, 2)),
        dims=("cell_time", "cell", "axis"),
        coords={"cell_time": [0.0, 1.0], "cell": [0, 1, 2], "axis": ["x", "y"]},
        name="position",
    )
    with pytest.raises(ValueError, match=r"^--metric position: has the dims cell, axis besides time; select one "):
        sensitivity._selected(position, [])
    with pytest.raises(ValueError, match=r"^--metric position: has the dim axis besides time; select one "):
        sensitivity._selected(position, [("cell", "0")])
    assert sensitivity._selected(position, [("cell", "1"), ("axis", "y")]).dims == ("cell_time",)


def test_the_sensitivity_command_ranks_the_parameters_and_draws_the_chart(tmp_path, monkeypatch, capsys):
    from angio_sweep.cli import main as cli

    run_design(write(tmp_path, MORRIS), tmp_path / "out", monkeypatch, lambda a1, a2, a3: 3 * a1 - a2)
    assert cli.main(["sensitivity", str(tmp_path / "out"), "--metric", "mass"]) == 0
    out = capsys.readouterr().out
    assert "mass at t = 0.004, by mu_star: a2 10 +- 0, a1 6 +- 0, a3 0 +- 0" in out
    png = tmp_path / "out" / "figures" / "sensitivity_mass_t0.004.png"
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert cli.main(["sensitivity", str(tmp_path / "out"), "--metric", "vessel_areaa"]) == 2
    assert "unknown metric 'vessel_areaa'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("experiment", "first_line"),
    [
        ("screen", "mass at t = 0.004 - screen: Morris design, 6 trajectories, 24 samples"),
        ("morris-small", "mass at t = 0.004 - morris-small: 6 trajectories, 24 samples"),  # "morris" once
    ],
)
def test_the_sensitivity_chart_title_names_the_design_once(tmp_path, monkeypatch, experiment, first_line):
    from angio_sweep.plotting.sensitivity import morris_figure

    run_design(write(tmp_path, MORRIS), tmp_path / "out", monkeypatch, lambda a1, a2, a3: 3 * a1 - a2)
    table = sensitivity.analyse(tmp_path / "out", metrics=["mass"], num_resamples=20)
    table.attrs["experiment"] = experiment
    title = morris_figure(table, "mass", 0.004).get_suptitle()
    assert title == f"{first_line}\nbars: 95 % bootstrap intervals (20 resamples)"


def test_plot_kind_sensitivity_redraws_the_charts_from_the_table(tmp_path, monkeypatch, capsys):
    from angio_sweep.cli import main as cli

    out = tmp_path / "out"
    run_design(write(tmp_path, MORRIS), out, monkeypatch, lambda a1, a2, a3: 3 * a1 - a2)
    assert cli.main(["plot", str(out), "--kind", "sensitivity"]) == 0
    assert "skipped sensitivity: no analysis/sensitivity.nc" in capsys.readouterr().err  # not analysed yet
    assert cli.main(["sensitivity", str(out), "--metric", "mass"]) == 0
    png = out / "figures" / "sensitivity_mass_t0.004.png"
    png.unlink()
    capsys.readouterr()
    assert cli.main(["plot", str(out), "--kind", "sensitivity"]) == 0
    assert str(png) in capsys.readouterr().out and png.read_bytes()[:4] == b"\x89PNG"


EXPLORE = """
[explore]
metric = "mass"
level = 4.0
key = "params.a1"
bracket = [1.0, 100.0]
scale = "log"
tol = 0.01
replicates = 2
[[explore.over]]
key = "params.a2"
values = [1.0, 2.0]
"""


def test_bisection_finds_a_known_threshold_and_refining_reuses_every_probe(tmp_path, monkeypatch, capsys):
    """mass = a1 * a2: the level 4 is crossed at a1 = 4 / a2, i.e. 4 and 2; found within the log tolerance."""
    from angio_sweep.cli import main as cli
    from angio_sweep.sweep.runlog import read_log

    monkeypatch.setattr("angio_sweep.simulation.simulate.run", fake_model(lambda a1, a2, a3: a1 * a2))
    path = write(tmp_path, EXPLORE)
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    table = xr.open_dataset(out / "analysis" / "explore.nc").load()
    assert table["outcome"].values.tolist() == ["converged", "converged"]
    for threshold, low, high, exact in zip(
        table["threshold"].values, table["low"].values, table["high"].values, (4.0, 2.0)
    ):
        assert low <= exact <= high and math.log10(high / low) <= 0.01
        assert abs(math.log10(threshold / exact)) <= 0.005  # the bracket's midpoint: half the tolerance
    started = sum(e["event"] == "start" for e in read_log(out))
    # refining the tolerance walks the same midpoints first: only the new ones run
    refined = tmp_path / "refined.toml"
    refined.write_text(path.read_text().replace("tol = 0.01", "tol = 0.002"))
    assert cli.main(["run", str(refined), "--out", str(out), "--serial", "--quiet"]) == 0
    new = sum(e["event"] == "start" for e in read_log(out)) - started
    assert 0 < new <= 2 * 2 * 3  # 2 searches x 2 replicates x at most 3 more halvings (log2(0.01/0.002) < 3)
    # the chart of the probes and thresholds, and its table
    capsys.readouterr()
    assert cli.main(["plot", str(out), "--kind", "explore"]) == 0
    assert (out / "figures" / "explore.png").read_bytes()[:4] == b"\x89PNG"
    probes = (out / "figures" / "explore.csv").read_text().splitlines()
    refined_table = xr.open_dataset(out / "analysis" / "explore.nc").load()
    assert probes[0].split(",")[-1] == "search" and len(probes) == 1 + refined_table.sizes["probe"]


def test_a_search_without_a_crossing_says_so(tmp_path, monkeypatch):
    from angio_sweep.cli import main as cli

    monkeypatch.setattr("angio_sweep.simulation.simulate.run", fake_model(lambda a1, a2, a3: a1 * a2))
    path = write(tmp_path, EXPLORE.replace("level = 4.0", "level = 1000.0"))
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--serial", "--quiet"]) == 1  # no threshold
    table = xr.open_dataset(tmp_path / "out" / "analysis" / "explore.nc").load()
    assert table["outcome"].values.tolist() == ["no crossing", "no crossing"]
    # every variable and coordinate has a long_name; the searched key's unit is in it; the search names a2
    for name, var in table.variables.items():
        assert var.attrs.get("long_name"), name
        assert "units" not in var.attrs or var.attrs["units"] != "1", name
    assert table["threshold"].attrs["long_name"].endswith("[length unit/time unit]")  # a1's unit
    assert "params.a2" in table["search"].attrs["long_name"]
    assert table["a2"].values.tolist() == [1.0, 2.0] and table["a2"].dims == ("search",)


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ('key = "params.a1"', 'key = "params.a11"', "'explore.key'"),
        ("bracket = [1.0, 100.0]", "bracket = [100.0, 1.0]", "'explore.bracket': expected [low, high] with low < high"),
        ("bracket = [1.0, 100.0]", "bracket = [0.0, 100.0]", "a log scale needs low > 0"),
        ("tol = 0.01", "tol = -1", "'explore.tol': expected a number > 0"),
        ('metric = "mass"', 'metric = "mass"\nlevels = 3', "unknown key 'explore.levels' (did you mean 'level'?)"),
        ('key = "params.a2"', 'key = "params.a1"', "conflicts with explore.key 'params.a1'"),
        (
            'bracket = [1.0, 100.0]\nscale = "log"',
            'bracket = [-5.0, 100.0]\nscale = "linear"',
            "'params.a1': expected a number in [0, inf), got -5.0 (probe params.a1 = -5",
        ),
    ],
)
def test_bad_searches_are_clean_errors(tmp_path, old, new, expected):
    path = write(tmp_path, EXPLORE.replace(old, new))
    with pytest.raises(ConfigError) as err:
        load_experiment(path)
    assert str(err.value).startswith(str(path)) and expected in str(err.value), str(err.value)


def fake_cells_model(function):
    """A ``simulate.run`` stand-in whose 'position' (cell_time, cell, axis) is ``function`` at cell 1, axis y
    and 0 elsewhere: only a --sel of that cell and axis sees the parameters."""

    def run(config, progress=None):
        n = config.time.steps
        p = config.params
        position = np.zeros((2, 3, 2))
        position[:, 1, 1] = float(function(p.a1, p.a2, p.a3))
        ds = xr.Dataset(
            {"position": (("cell_time", "cell", "axis"), position), "step": ("cell_time", np.array([0, n]))},
            coords={"cell_time": [0.0, config.time.t_end], "cell": [0, 1, 2], "axis": ["x", "y"]},
        )
        ds.attrs.update(
            status="completed", config_json=config.to_json(), wall_time=0.0, steps_taken=n, name=config.name
        )
        return ds

    return run


def test_sel_takes_one_label_of_a_run_variables_dims_before_the_indices(tmp_path, monkeypatch, capsys):
    from angio_sweep.cli import main as cli

    monkeypatch.setattr("angio_sweep.simulation.simulate.run", fake_cells_model(lambda a1, a2, a3: 3 * a1 - a2))
    run_sweep(
        load_experiment(write(tmp_path, MORRIS)), SweepOptions(out_dir=tmp_path / "out", mode="serial", quiet=True)
    )
    table = sensitivity.analyse(
        tmp_path / "out", metrics=["position"], times=[0.004], selections=[("cell", "1"), ("axis", "y")]
    )
    mu_star = table["mu_star"].sel(metric="position").isel(time=0)
    np.testing.assert_allclose(mu_star.sel(parameter=["a1", "a2", "a3"]), [3 * 2.0, 1 * 10.0, 0.0], atol=1e-9)
    assert table.attrs["selection"] == "cell=1 axis=y"
    out = str(tmp_path / "out")
    assert (
        cli.main(["sensitivity", out, "--time", "0.004", "--metric", "position", "--sel", "cell=1", "--sel", "axis=y"])
        == 0
    )
    assert "samples at cell=1 axis=y ->" in capsys.readouterr().out
    assert cli.main(["sensitivity", out, "--time", "0.004", "--metric", "position", "--sel", "cell=1"]) == 2
    err = capsys.readouterr().err
    assert "--metric position: has the dim axis besides time; select one label of each, e.g. --sel axis=x" in err
    assert cli.main(["sensitivity", out, "--time", "0.004", "--metric", "position", "--sel", "sample=0"]) == 2
    assert "--sel sample=0: the indices need every sample of the design" in capsys.readouterr().err
    assert (
        cli.main(["sensitivity", out, "--time", "0.004", "--metric", "position", "--sel", "cells=1", "--sel", "axis=y"])
        == 2
    )
    assert "--sel cells=1: no metric has a dim 'cells'; their dims besides time: axis, cell" in capsys.readouterr().err
    assert (
        cli.main(["sensitivity", out, "--time", "0.004", "--metric", "position", "--sel", "cell=7", "--sel", "axis=y"])
        == 2
    )
    assert "--sel cell=7: no label '7' on 'cell'; its labels: 0, 1, 2" in capsys.readouterr().err
