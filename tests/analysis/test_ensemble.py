"""analysis.ensemble: replicate statistics (ddof 1, standard error), paired and unpaired differences, the CLI."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from angio_sweep.analysis import metrics
from angio_sweep.analysis.ensemble import ensemble_differences, ensemble_table, format_table, replicate_stats
from angio_sweep.cli import main as cli
from angio_sweep.sweep.runfile import read_run


def test_replicate_stats_uses_ddof_1_and_skips_nan():
    da = xr.DataArray([[1.0, 2.0, 3.0, 4.0, np.nan], [5.0, np.nan, np.nan, np.nan, np.nan]], dims=("grid", "seed"))
    stats = replicate_stats(da)
    assert stats["n"].values.tolist() == [4, 1]
    assert stats["mean"].values[0] == pytest.approx(2.5)
    # sample std of 1..4: sqrt(5/3) = 1.29099 (ddof 0 would give 1.11803)
    assert stats["std"].values[0] == pytest.approx(np.sqrt(5 / 3), rel=1e-12)
    assert stats["sem"].values[0] == pytest.approx(np.sqrt(5 / 3) / 2, rel=1e-12)
    assert stats["mean"].values[1] == 5.0 and np.isnan(stats["std"].values[1]) and np.isnan(stats["sem"].values[1])


def test_replicate_stats_needs_the_replicate_dim():
    with pytest.raises(ValueError, match="'seed' is not a dimension"):
        replicate_stats(xr.DataArray([1.0, 2.0], dims="run"))


def test_paired_se_is_the_se_of_per_seed_differences(rng):
    shared = rng.normal(100.0, 10.0, 6)  # seed-to-seed spread common to both grids
    jitter = np.array([0.1, -0.2, 0.05, 0.15, -0.1, 0.0])
    da = xr.DataArray(
        np.stack([shared + 2.0 + jitter, shared]), dims=("grid", "seed"), coords={"grid": ["256", "1000"]}
    )
    diff = ensemble_differences(da, "grid", "1000").sel(grid="256")
    assert float(diff["difference"]) == pytest.approx(2.0 + jitter.mean())
    assert float(diff["difference_paired"]) == pytest.approx(2.0 + jitter.mean())
    assert float(diff["se_paired"]) == pytest.approx(np.std(jitter, ddof=1) / np.sqrt(6), rel=1e-12)
    se_a, se_b = np.std(shared + jitter, ddof=1) / np.sqrt(6), np.std(shared, ddof=1) / np.sqrt(6)
    assert float(diff["se_unpaired"]) == pytest.approx(np.hypot(se_a, se_b), rel=1e-12)
    assert float(diff["se_paired"]) < 0.05 * float(diff["se_unpaired"])
    assert int(diff["n_pairs"]) == 6
    assert float(diff["relative_difference"]) == pytest.approx((2.0 + jitter.mean()) / shared.mean())


def test_paired_difference_uses_only_seeds_present_in_both():
    da = xr.DataArray([[1.0, 2.0, np.nan], [0.0, 0.5, 7.0]], dims=("grid", "seed"), coords={"grid": [1, 2]})
    diff = ensemble_differences(da, "grid", 2).sel(grid=1)
    assert int(diff["n_pairs"]) == 2
    assert float(diff["difference_paired"]) == pytest.approx(1.25)  # (1 + 1.5) / 2
    assert float(diff["difference"]) == pytest.approx(1.5 - 2.5)  # the means over what each has


TINY = """
[experiment]
name = "tiny-ensemble"
scene = "tumour"
[params]
M = 0.0
noise = 0.0
[time]
t_end = 0.2
dt = 0.01
[output]
field_interval = 0.1
cell_interval = 0.1
[sweep]
replicates = 3
[[sweep.axes]]
name = "grid"
key = "grid.shape"
values = [[16, 16], [24, 24]]
labels = ["16", "24"]
"""


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    """One small sweep (2 grids x 3 seeds, M = 0) shared by the CLI tests."""
    folder = tmp_path_factory.mktemp("ensemble")
    path = folder / "tiny.toml"
    path.write_text(TINY)
    out = folder / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    return out


def test_cli_ensemble_prints_the_statistics_of_the_runs(tiny_sweep, capsys):
    out = tiny_sweep
    assert (
        cli.main(
            [
                "ensemble",
                str(out),
                "--times",
                "0.2",
                "--by",
                "grid",
                "--reference",
                "24",
                "--metrics",
                "vessel_area",
                "leading_x",
            ]
        )
        == 0
    )
    lines = capsys.readouterr().out.splitlines()
    rows = {tuple(c.strip() for c in line.strip("|").split("|")[:3]): line for line in lines[3:]}
    assert len(rows) == 4
    # the same numbers straight from the run files
    from angio_sweep.plotting.collection import load_collection

    collection = load_collection(out)
    lead = np.empty((2, 3))
    for i, grid in enumerate(["16", "24"]):
        for j, seed in enumerate(collection.points["seed"].values.tolist()):
            ds = read_run(collection.paths[collection.run_at({"grid": grid, "seed": seed})])
            lead[i, j] = float(metrics.leading_x(ds["position"]).sel(cell_time=0.2, method="nearest"))
    cells = [c.strip() for c in rows[("leading_x", "0.2", "16")].strip("|").split("|")]
    assert cells[3] == "3"
    assert float(cells[4]) == pytest.approx(lead[0].mean(), rel=1e-3)
    assert float(cells[5]) == pytest.approx(lead[0].std(ddof=1) / np.sqrt(3), rel=2e-2)
    d = lead[0] - lead[1]
    assert float(cells[6]) == pytest.approx(d.mean(), rel=2e-2, abs=1e-3)
    assert float(cells[8]) == pytest.approx(d.std(ddof=1) / np.sqrt(3), rel=2e-2, abs=1e-3)
    reference_row = [c.strip() for c in rows[("leading_x", "0.2", "24")].strip("|").split("|")]
    assert reference_row[6] == "(reference)"


def test_cli_ensemble_rejects_an_unknown_dim_or_label(tiny_sweep, capsys):
    out = tiny_sweep
    assert cli.main(["ensemble", str(out), "--by", "mu"]) == 2
    assert "no sweep dim 'mu'" in capsys.readouterr().err
    assert cli.main(["ensemble", str(out), "--by", "grid", "--reference", "1000"]) == 2
    assert "not a label of 'grid'" in capsys.readouterr().err


def test_format_table_without_a_reference():
    da = xr.DataArray([[1.0, 3.0]], dims=("time", "seed"), coords={"time": [10.0]}, name="vessel_area")
    table = ensemble_table(xr.Dataset({"vessel_area": da}), ["vessel_area"], [10.0])
    text = format_table(table)
    assert "| vessel_area | 10 | 2 | 2 | 1 |" in text
