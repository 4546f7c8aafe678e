"""The work-precision tables shipped as package data: they load, carry their provenance, and suggest answers from them."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from angio_sweep.analysis.workprecision import FORMAT, suggest
from angio_sweep.analysis.workprecision.shipped import (
    SHIPPED_FORMAT,
    is_smoke,
    read_shipped,
    shipped_dir,
    shipped_tables,
    write_shipped,
)
from angio_sweep.cli.suggest import suggest_main

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = shipped_tables()


def test_the_package_ships_tables_of_the_tumour_scene():
    assert shipped_dir().is_dir()
    assert shipped_tables("tumour"), "no shipped table of the tumour scene"
    assert {p.stem for p in SHIPPED} == {p.stem for p in shipped_dir().glob("*.csv")}  # each JSON has its CSV


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_a_shipped_table_loads_and_carries_its_provenance(path):
    meta = json.loads(path.read_text())
    assert meta["format"] == SHIPPED_FORMAT
    prov = meta["provenance"]
    assert re.fullmatch(r"[0-9a-f]{40}", prov["commit"]), prov["commit"]
    assert isinstance(prov["commit_dirty"], bool)
    assert re.fullmatch(r"\d{4}-\d\d-\d\d( to \d{4}-\d\d-\d\d)?", prov["dates"]), prov["dates"]
    assert (ROOT / prov["study_file"]).is_file(), f"{prov['study_file']}: the study file is not in the repository"
    assert prov["reference"]["method"] and prov["reference"]["space_order"] in (2, 4)
    assert prov["methods"] and prov["times"] and prov["smoke"] is False
    assert "ship-table" in prov["regenerate"]
    table = read_shipped(path)
    assert table.attrs["format"] == FORMAT and table.attrs["scene"] == prov["scene"]
    ref = np.flatnonzero(table["role"].values == "reference")
    assert ref.size == 1 and table["grid"].values[ref[0]] == prov["reference"]["grid"]
    assert table["dt"].values[ref[0]] == prov["reference"]["dt"]
    assert np.all(table["time"].values == prov["times"])
    assert np.all(table["status"].values == "completed")
    assert all(isinstance(v, str) for v in table["solver"].values)  # empty strings stay strings
    assert suggest(table, np.inf), "no run of the table has a measured total error"


def _table(smoke=None, text="") -> xr.Dataset:
    attrs = {"format": FORMAT, "scene": "tumour", "reference_points": 256**2, "reference": "synthetic"}
    attrs.update(noise="noise off", study="tiny", study_text=text, params_json=json.dumps({"mu": 10.0}))
    if smoke is not None:
        attrs["smoke"] = int(smoke)
    rows = [("reference", "reference", "256x256", 256, 1e-4, 0.0, 500.0), ("method", "a", "64x64", 64, 4e-3, 8e-3, 1.0)]
    cols = list(zip(*rows))
    return xr.Dataset(
        {
            "role": ("row", np.array(cols[0], object)),
            "method": ("row", np.array(cols[1], object)),
            "solver": ("row", np.array(["", ""], object)),
            "stepper_json": ("row", np.array(['{"name": "semi-implicit", "space_order": 2}'] * 2, object)),
            "grid": ("row", np.array(cols[2], object)),
            "points": ("row", np.array(cols[3]) ** 2),
            "dt": ("row", np.array(cols[4])),
            "dx": ("row", 50.0 / np.array(cols[3])),
            "run_id": ("row", np.array(["0" * 16, "1" * 16], object)),
            "status": ("row", np.array(["completed"] * 2, object)),
            "wall_time": ("row", np.array(cols[6]) + 1.0),
            "time_": ("row", np.zeros(2)),
            "field_l2": (("row", "time"), np.array(cols[5])[:, None] * [1.0, 2.0]),
            "compute_time": (("row", "time"), np.array(cols[6])[:, None] * [0.5, 1.0]),
        },
        coords={"row": np.arange(2), "time": [0.5, 1.0]},
        attrs=attrs,
    ).drop_vars("time_")


def test_a_table_written_as_shipped_reads_back_the_same(tmp_path):
    table = _table(smoke=False)
    prov = {"study": "tiny", "smoke": False, "study_file": "", "commit": "x", "dates": "d", "angio_sweep_version": "v"}
    prov["reference"] = {"method": "semi-implicit", "space_order": 2, "grid": "256x256", "dt": 1e-4}
    write_shipped(table, prov, tmp_path, "tiny")
    back = read_shipped(tmp_path / "tiny.json")
    for name in table.data_vars:
        assert back[name].dims == table[name].dims
        assert list(back[name].values.ravel()) == list(table[name].values.ravel()), name
    assert suggest(back, 1e-2) == suggest(table, 1e-2)
    assert json.loads(back.attrs["provenance_json"]) == prov


def test_suggest_answers_from_the_shipped_tables_when_results_hold_none(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # a fresh clone: no results/
    assert suggest_main(["tumour", "--tol", "1e-2"]) == 0
    out = capsys.readouterr().out
    assert "no work-precision results of scene 'tumour' under results/: answering from the shipped tables" in out
    for path in shipped_tables("tumour"):
        assert f"  {path.stem} (study experiments/" in out  # which table, its study, commit and reference
    assert "  use grid " in out and "from the shipped table " in out
    assert "SMOKE" not in out


def test_suggest_marks_an_answer_from_a_smoke_study(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    folder = tmp_path / "results" / "wp-quick" / "analysis"
    folder.mkdir(parents=True)
    _table(smoke=True).to_netcdf(folder / "workprecision.nc")
    assert suggest_main(["tumour", "--tol", "2e-2"]) == 0
    out = capsys.readouterr().out
    assert "within 0.02 at t = 1 [SMOKE STUDY: not for conclusions]" in out
    assert "  use [SMOKE STUDY] grid 64x64" in out
    assert "[SMOKE STUDY]: from tiny, a smoke study" in out and "--shipped" in out
    assert "shipped tables" not in out.splitlines()[0]  # the user's results answer, the shipped ones are not read
    assert suggest_main(["tumour", "--tol", "1e-2", "--shipped"]) == 0
    out = capsys.readouterr().out
    assert "as asked (--shipped): answering from the shipped tables" in out and "SMOKE" not in out
    assert suggest_main(["tumour", "--tol", "1e-2", "--shipped", "--data", str(folder / "workprecision.nc")]) == 2


def test_a_smoke_study_is_one_that_says_so():
    assert is_smoke(_table(smoke=True)) and not is_smoke(_table(smoke=False))
    # tables written before [study] smoke: the study file's own words
    assert is_smoke(_table(text="# A tiny study. Not for conclusions: see wp-tumour.toml."))
    assert not is_smoke(_table(text="# A full study."))
    assert not is_smoke(_table(smoke=False, text="not for conclusions"))  # the key, where given, decides


def test_read_shipped_names_the_file_it_cannot_read(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(ValueError, match=r"bad\.json: not a shipped work-precision table"):
        read_shipped(bad)
    bad.write_text(json.dumps({"format": SHIPPED_FORMAT, "table": "x.csv"}))
    with pytest.raises(ValueError, match=r"bad\.json: key 'attrs' missing"):
        read_shipped(bad)


def test_the_smoke_study_says_it_is_one_and_the_full_studies_do_not():
    from angio_sweep.sweep.experiment import load_experiment

    assert load_experiment(ROOT / "experiments" / "wp-quick.toml").study.smoke is True
    assert load_experiment(ROOT / "experiments" / "wp-tumour.toml").study.smoke is False
