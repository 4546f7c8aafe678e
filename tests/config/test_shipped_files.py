"""Every experiment file shipped in experiments/ validates and plans, through the one loader and the CLI."""

from __future__ import annotations

from pathlib import Path

import pytest

from angio_sweep.cli import main as cli
from angio_sweep.config.steppers import PointwiseStepper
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


# files whose documented results are second order pin it (their pages' numbers stay reproducible)
SECOND_ORDER = {
    "ensemble-tumour-ode",
    "explore-tumour-mu",
    "explore-tumour-mu-ode",
    "morris-tumour",
    "morris-tumour-ode",
    "resolved-check-tumour",
    "resolved-check-tumour-mu100",
    "resolved-check-tumour-ode",
    "stability-map",
    "wp-quick",
    "wp-resolved-tumour",
    "wp-resolved-tumour-mu100",
    "wp-sprouting",
    "wp-tumour",
}
# compare the two: the ODE ensembles, and the fourth-order studies' second-order method rows
BOTH_ORDERS = {
    "ensemble-tumour-ode-orders",
    "wp-resolved-tumour-order4",
    "wp-resolved-tumour-order4-t10",
    "wp-resolved-tumour-mu100-order4-t10",
}
SCENE_FILES = {p.stem for p in SHIPPED if not p.stem.startswith(("wp-", "resolved-", "stability-", "ensemble-"))}


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_file_runs_at_its_documented_order(path):
    runs = load_experiment(path).runs
    orders = {run.stepper.space_order for run in runs}
    if path.stem in SECOND_ORDER:
        assert orders == {2}
    elif path.stem in BOTH_ORDERS:
        assert orders == {2, 4}
    else:  # a scene file, or a fourth-order study
        for run in runs:
            assert run.stepper.space_order == type(run.stepper).model_fields["space_order"].default == 4 or (
                run.stepper.name == "pointwise-exact" and run.stepper.space_order == PointwiseStepper().space_order
            ), run.stepper


def test_the_scene_files_use_the_default_order():
    """tumour, sprouting, chemotaxis, collision, fig-*, paper-sweep, quick: no stepper.space_order of their own."""
    assert {"tumour", "sprouting", "chemotaxis", "collision", "paper-sweep", "quick"} <= SCENE_FILES
    for stem in SCENE_FILES - SECOND_ORDER:
        assert "space_order" not in (EXPERIMENTS / f"{stem}.toml").read_text(), stem
