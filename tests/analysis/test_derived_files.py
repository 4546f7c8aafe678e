"""Derived tables read back checked: a metric name from sensitivity.nc is never a path, and a damaged
sensitivity.nc or explore.nc is an error naming the file (exit 2), not fill values or a traceback."""

from __future__ import annotations

import os

import pytest
from conftest import flip_byte_in
from test_sensitivity import EXPLORE, MORRIS, fake_model, run_design, write

from angio_sweep.cli import main as cli
from angio_sweep.sweep.derived import read_table
from angio_sweep.sweep.runfile import write_run


@pytest.fixture
def analysed(tmp_path, monkeypatch):
    out = tmp_path / "out"
    run_design(write(tmp_path, MORRIS), out, monkeypatch, lambda a1, a2, a3: 3 * a1 - a2)
    assert cli.main(["sensitivity", str(out), "--metric", "mass"]) == 0
    return out


def test_a_metric_name_that_is_a_path_writes_no_file_outside_the_folder(analysed, tmp_path, capsys):
    table_path = analysed / "analysis" / "sensitivity.nc"
    table = read_table(table_path)
    write_run(table.assign_coords(metric=["../../../escaped"]), table_path)
    capsys.readouterr()
    assert cli.main(["plot", str(analysed), "--kind", "sensitivity"]) == 0
    written = capsys.readouterr().out.split()
    assert written and all(os.path.dirname(p) == str(analysed / "figures") for p in written)
    assert [p.parent for p in tmp_path.rglob("*escaped*.png")] == [analysed / "figures"]


def test_a_damaged_sensitivity_table_is_an_error_naming_it(analysed, capsys):
    table_path = analysed / "analysis" / "sensitivity.nc"
    flip_byte_in(table_path, "mu_star")
    assert cli.main(["plot", str(analysed), "--kind", "sensitivity"]) == 2
    err = capsys.readouterr().err
    assert f"{table_path}: its data does not read back" in err and "angio-sweep sensitivity" in err
    assert "Traceback" not in err
    assert cli.main(["sensitivity", str(analysed), "--metric", "mass"]) == 0  # writes it again
    assert cli.main(["plot", str(analysed), "--kind", "sensitivity"]) == 0


def test_a_damaged_explore_table_is_an_error_naming_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("angio_sweep.simulation.simulate.run", fake_model(lambda a1, a2, a3: a1 * a2))
    path = write(tmp_path, EXPLORE)
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    table_path = out / "analysis" / "explore.nc"
    flip_byte_in(table_path, "probe_value")
    capsys.readouterr()
    assert cli.main(["plot", str(out), "--kind", "explore"]) == 2
    err = capsys.readouterr().err
    assert f"{table_path}: its data does not read back" in err and "Traceback" not in err
    assert cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0  # writes it again
    assert cli.main(["plot", str(out), "--kind", "explore"]) == 0


def test_a_sensitivity_table_the_runs_no_longer_match_is_stale(analysed, tmp_path, monkeypatch, capsys):
    from angio_sweep.sweep.folder import read_manifest
    from angio_sweep.sweep.runfile import run_path

    assert cli.main(["plot", str(analysed), "--kind", "sensitivity"]) == 0
    run_path(analysed, read_manifest(analysed)["runs"][0]["run_id"]).unlink()
    run_design(tmp_path / "design.toml", analysed, monkeypatch, lambda a1, a2, a3: 3 * a1 - a2)  # computed again
    capsys.readouterr()
    assert cli.main(["plot", str(analysed), "--kind", "sensitivity"]) == 2
    err = capsys.readouterr().err
    assert f"{analysed / 'analysis' / 'sensitivity.nc'}: stale: the folder's runs" in err
    assert cli.main(["sensitivity", str(analysed), "--metric", "mass"]) == 0
    assert cli.main(["plot", str(analysed), "--kind", "sensitivity"]) == 0
