"""sweep.json of the wrong structure, truncated, or with a run id that is a path: a clean error naming the
file and the key, never a traceback, never a read outside the folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import experiment_text

from angio_sweep.cli import main as cli
from angio_sweep.sweep.atomic import write_json_atomic
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.folder import MANIFEST, build_manifest, read_manifest
from angio_sweep.sweep.manifest_check import manifest_problem

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
TWO = experiment_text("two", field_interval=None, cell_interval=None, replicates=2)


@pytest.mark.parametrize("path", sorted(EXPERIMENTS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_experiments_manifest_passes_the_check(path):
    assert manifest_problem(build_manifest(load_experiment(path))) is None


@pytest.fixture
def folder(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text(TWO)
    out = tmp_path / "out"
    out.mkdir()
    write_json_atomic(out / MANIFEST, build_manifest(load_experiment(path)))
    return out


def edit(folder: Path, change) -> None:
    manifest = json.loads((folder / MANIFEST).read_text())
    change(manifest)
    (folder / MANIFEST).write_text(json.dumps(manifest))


BROKEN = {
    "runs-a-number": (lambda m: m.update(runs=5), "'runs': expected a list of runs, got 5"),
    "runs-of-strings": (lambda m: m.update(runs=["a", "b"]), "'runs[0]': expected a table"),
    "run-id-a-path": (
        lambda m: m["runs"][0].update(run_id="../../elsewhere"),
        "'runs[0].run_id': expected 16 hexadecimal digits, got '../../elsewhere'",
    ),
    "run-id-absolute": (lambda m: m["runs"][1].update(run_id="/etc/passwd"), "'runs[1].run_id'"),
    "run-id-a-number": (lambda m: m["runs"][0].update(run_id=7), "'runs[0].run_id'"),
    "a-run-missing": (lambda m: m["runs"].pop(), "'runs': expected 2 runs (shape [2]), got 1"),
    "index-not-ints": (lambda m: m["runs"][0].update(index=["x"]), "'runs[0].index'"),
    "index-a-number": (lambda m: m["runs"][0].update(index=5), "'runs[0].index': expected 1 integers >= 0"),
    "index-negative": (lambda m: m["runs"][1].update(index=[-1]), "'runs[1].index': expected 1 integers >= 0"),
    "dims-a-number": (lambda m: m.update(dims=[5]), "'dims': expected a list of names, got [5]"),
    "dims-an-empty-name": (lambda m: m.update(dims=[""]), "'dims': expected a list of names"),
    "shape-negative": (lambda m: m.update(shape=[-1]), "'shape': expected 1 integers >= 0 (one per dim), got [-1]"),
    "shape-a-string": (lambda m: m.update(shape=["2"]), "'shape': expected 1 integers >= 0"),
    # a dim of length 0 is a valid shape: the count of runs is what is wrong
    "shape-zero": (lambda m: m.update(shape=[0]), "'runs': expected 0 runs (shape [0]), got 2"),
    "coords-a-list": (lambda m: m["runs"][0].update(coords=[1]), "'runs[0].coords'"),
    "dims-a-string": (lambda m: m.update(dims="seed"), "'dims': expected a list of names"),
    "shape-mismatch": (lambda m: m.update(shape=[1, 2]), "'shape': expected 1 integers"),
    "experiment-missing": (lambda m: m.pop("experiment"), "'experiment': expected a string"),
    "coordinates-short": (lambda m: m.update(coordinates={"x": [1]}), "'coordinates.x': expected one value per run"),
    "design-a-list": (lambda m: m.update(design=[1]), "'design': expected a table or null"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_a_manifest_of_the_wrong_structure_is_a_clean_error_naming_it(folder, case):
    change, expected = BROKEN[case]
    edit(folder, change)
    with pytest.raises(ValueError) as err:
        read_manifest(folder)
    assert str(err.value).startswith(f"{folder / MANIFEST}: not a valid sweep manifest: ") and expected in str(
        err.value
    ), str(err.value)


@pytest.mark.parametrize(
    "text", ['{"format": "angio-sweep sweep manifest 1", "runs": [', "", "[1, 2]", "null", "\xff\xfe"]
)
def test_a_truncated_or_foreign_manifest_names_the_file(folder, text):
    (folder / MANIFEST).write_bytes(text.encode("latin-1"))
    with pytest.raises(ValueError) as err:
        read_manifest(folder)
    assert str(err.value).startswith(f"{folder / MANIFEST}: not a")


@pytest.mark.parametrize("command", ["status", "plot"])
def test_commands_on_a_manifest_with_a_path_for_a_run_id_exit_2_and_read_nothing_outside(
    folder, tmp_path, capsys, command
):
    outside = tmp_path / "elsewhere.nc"
    outside.write_bytes(b"CDF\x01 not for this folder")
    edit(folder, lambda m: m["runs"][0].update(run_id="../elsewhere"))
    assert cli.main([command, str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {folder / MANIFEST}: not a valid sweep manifest: 'runs[0].run_id'"), err


@pytest.mark.parametrize("command", ["status", "plot", "sensitivity"])
def test_commands_on_a_manifest_with_runs_a_number_exit_2(folder, capsys, command):
    edit(folder, lambda m: m.update(runs=5))
    assert cli.main([command, str(folder)]) == 2
    assert f"{folder / MANIFEST}: not a valid sweep manifest: 'runs'" in capsys.readouterr().err


def test_run_writes_a_damaged_manifest_again(folder, tmp_path):
    (folder / MANIFEST).write_text('{"runs": 5')
    assert cli.main(["run", str(tmp_path / "two.toml"), "--out", str(folder), "--serial", "--quiet"]) == 0
    assert read_manifest(folder)["experiment"] == "two"
