"""Every experiment file shipped in experiments/ validates and plans, through the one loader and the CLI."""

from __future__ import annotations

from pathlib import Path

import pytest

from angio_sweep.cli import main as cli
from angio_sweep.sweep.experiment import load_experiment

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
SHIPPED = sorted(EXPERIMENTS.glob("*.toml"))


def test_there_are_shipped_files_of_both_kinds():
    kinds = {load_experiment(p).study is not None for p in SHIPPED}
    assert len(SHIPPED) >= 10 and kinds == {True, False}


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_file_validates_and_plans(path, tmp_path, capsys):
    assert cli.main(["validate", str(path)]) == 0
    assert "valid" in capsys.readouterr().out
    assert cli.main(["plan", str(path), "--out", str(tmp_path / "out"), "--no-timing"]) == 0
    out = capsys.readouterr().out
    experiment = load_experiment(path)
    n = len(experiment.sweep.unique_runs)
    assert f": {n} run{'s' * (n != 1)} -> " in out and f"0 completed, 0 failed, 0 running, {n} missing" in out
    assert not (tmp_path / "out").exists()  # planning writes nothing
