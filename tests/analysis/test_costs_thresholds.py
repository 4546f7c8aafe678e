"""analysis.costs and analysis.thresholds on real folders: a tiny sweep, and a search on a stand-in model."""

from __future__ import annotations

import math

import pytest
import xarray as xr
from test_sensitivity import EXPLORE, fake_model, write

from angio_sweep.analysis import costs, thresholds
from angio_sweep.cli import main as cli
from angio_sweep.sweep.runfile import read_run


def test_costs_add_up_the_runs_of_a_folder(experiment_file, tmp_path, capsys):
    out = tmp_path / "out"
    path = experiment_file(name="costs", replicates=2)
    assert cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    c = costs.folder_costs(out)
    runs = [read_run(p) for p in sorted(out.glob("*.nc"))]
    assert (c["runs"], c["slots"]) == (2, 1)
    assert c["sum_elapsed"] == pytest.approx(sum(float(ds["elapsed"].values[-1]) for ds in runs), rel=1e-12)
    assert c["sum_wall_time"] == pytest.approx(sum(float(ds.attrs["wall_time"]) for ds in runs), rel=1e-12)
    # the sweep's span holds its runs: slots x wall - their wall times is what the runner spent
    assert c["wall"] >= max(float(ds.attrs["wall_time"]) for ds in runs) > 0
    assert c["overhead_wall_time"] == pytest.approx((c["wall"] - c["sum_wall_time"]) / 2)
    assert cli.main(["costs", str(out)]) == 0
    assert "2 completed runs on 1 slot(s)" in capsys.readouterr().out
    assert cli.main(["costs", str(tmp_path / "nowhere")]) == 2


def test_a_deterministic_model_has_its_replicate_band_on_the_bracket(tmp_path, monkeypatch, capsys):
    """mass = a1 * a2 for every seed: every replicate agrees, so the band is the final bracket itself."""
    monkeypatch.setattr("angio_sweep.simulation.simulate.run", fake_model(lambda a1, a2, a3: a1 * a2))
    out = tmp_path / "out"
    assert cli.main(["run", str(write(tmp_path, EXPLORE)), "--out", str(out), "--serial", "--quiet"]) == 0
    table = xr.open_dataset(out / "analysis" / "explore.nc").load()
    band = thresholds.replicate_band(out, table)
    assert list(band) == [str(v) for v in table["search"].values.tolist()]
    for i, (low, high) in enumerate(band.values()):
        assert (low, high) == (table["low"].values[i], table["high"].values[i])
    capsys.readouterr()
    assert cli.main(["thresholds", str(out)]) == 0
    assert capsys.readouterr().out.count("replicates disagree within") == 2
    # the same folder read as a search still running (no table yet): the bracket so far holds the threshold
    (out / "analysis" / "explore.nc").unlink()
    assert cli.main(["thresholds", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and all("(running)" in line and "bracket so far" in line for line in lines)
    so_far = thresholds.bracket_so_far(out, "mass", 0.004, 4.0, "params.a1", "params.a2")
    for a2, exact in ((1.0, 4.0), (2.0, 2.0)):
        below, above, _ = so_far[str(a2)]
        assert below < exact <= above and math.isfinite(below)
