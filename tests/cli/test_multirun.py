"""cli: --sweep adds axes from the command line (multirun); each invocation gets a results folder of its own."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import xarray as xr

from angio_sweep.api import open_sweep
from angio_sweep.cli import main as cli
from angio_sweep.config.errors import ConfigError
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.folder import read_manifest
from angio_sweep.sweep.multirun import split_values

TINY = '[experiment]\nname = "mine"\nscene = "tumour"\n[grid]\nshape = [16, 16]\n[time]\nt_end = 0.02\n'
AXIS = '[[sweep.axes]]\nname = "mu"\nkey = "params.mu"\nvalues = [1.0, 10.0]\n'
MULTIRUN = ["--sweep", "params.mu=1,10", "--sweep", "params.M=0,1"]
FOLDER = Path("results/mine+params.M=0,1+params.mu=1,10")


@pytest.fixture
def tiny(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)  # default folders under results/ of the test's own directory
    path = tmp_path / "mine.toml"
    path.write_text(TINY)
    return path


def test_split_values_keeps_lists_tables_and_quoted_commas_whole():
    assert split_values("1,10,100") == ["1", "10", "100"]
    assert split_values("[32,32], [64,64]") == ["[32,32]", "[64,64]"]
    assert split_values('{kind="none"},"a,b"') == ['{kind="none"}', '"a,b"']


def test_sweep_adds_product_axes_to_a_file_without_a_sweep(tiny, capsys):
    experiment = load_experiment(tiny, sweeps=["params.mu=1,10,100", "params.M=0,1"])
    assert experiment.sweep.dims == ("mu", "M")
    assert [(r.config.params.mu, r.config.params.M) for r in experiment.sweep.runs][:3] == [
        (1.0, 0.0),
        (1.0, 1.0),
        (10.0, 0.0),
    ]
    assert cli.main(["validate", str(tiny), *MULTIRUN]) == 0
    out = capsys.readouterr().out
    assert f"valid, 4 runs -> {FOLDER}/" in out and "axis mu       (2) params.mu: 1, 10" in out


def test_sweep_after_the_files_own_axes_and_lists_labelled_by_their_text(tiny, tmp_path):
    tiny.write_text(TINY + AXIS)
    experiment = load_experiment(tiny, sweeps=["grid.shape=[16,16],[24,24]"])
    assert experiment.sweep.dims == ("mu", "shape")
    assert experiment.sweep.axes[1].labels == ("[16,16]", "[24,24]")
    assert list(experiment.sweep.runs[-1].config.grid.shape) == [24, 24]


@pytest.mark.parametrize(
    ("sweeps", "expected"),
    [
        (
            ["params.mux=1,10"],
            "--sweep params.mux=1,10: 'params.mux' names no setting: no 'mux' in params (did you mean 'mu'?)",
        ),
        (["params.M=-1,1"], "--sweep params.M=-1,1: 'params.M': expected a number in [0, inf), got -1.0 (in the 1 run"),
        (["params.mu=1,1"], "--sweep params.mu=1,1: value 2: expected distinct values, got 1 again (also value 1)"),
        (["params.mu=1,[2"], "--sweep params.mu=1,[2: '[2' is not a TOML value"),
        (["params.mu"], "--sweep params.mu: expected KEY=V1,V2,... with KEY a dotted path"),
        (["params.mu=1", "params.mu=2"], "--sweep params.mu=2: 'params.mu' is also swept by --sweep params.mu=1"),
    ],
    ids=["unknown-key", "bad-value", "duplicate-value", "not-toml", "no-values", "twice"],
)
@pytest.mark.parametrize("command", ["validate", "run", "plan"])
def test_bad_sweeps_are_errors_naming_the_sweep(tiny, capsys, sweeps, expected, command):
    args = [command, str(tiny), *(a for s in sweeps for a in ("--sweep", s))]
    assert cli.main(args + (["--serial"] if command == "run" else [])) == 2
    assert expected in capsys.readouterr().err
    assert not Path("results").exists()


def test_sweep_of_a_key_the_file_sweeps_says_how_to_replace_it(tiny, capsys):
    tiny.write_text(TINY + AXIS)
    assert cli.main(["run", str(tiny), "--sweep", "params.mu=3,4", "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert (
        "--sweep params.mu=3,4: 'params.mu' is already swept by axis 'mu' (sweep.axes[0]: 1.0, 10.0) in mine.toml; "
        "to replace that axis's values, use --set sweep.axes[0].values=[...] instead, or edit mine.toml"
    ) in err
    assert cli.main(["validate", str(tiny), "--sweep", "params.M=0,1", "--set", "params.M=1"]) == 2
    assert "--sweep params.M=0,1: 'params.M' is also set by --set params.M=1" in capsys.readouterr().err


def test_sweep_on_a_study_is_refused(capsys):
    study = Path(__file__).resolve().parents[2] / "experiments" / "wp-quick.toml"
    assert cli.main(["validate", str(study), "--sweep", "params.mu=1,10"]) == 2
    assert "has a [study] section, which sets its own runs; --sweep adds axes" in capsys.readouterr().err


def test_multirun_runs_records_resumes_and_has_its_own_folder(tiny, capsys):
    assert cli.main(["run", str(tiny), "--serial", "--quiet"]) == 0  # the file as written
    assert cli.main(["run", str(tiny), "--serial", "--quiet", "--set", "params.mu=5"]) == 0
    assert cli.main(["run", str(tiny), *MULTIRUN, "--dry-run"]) == 0
    assert "0 completed, 0 failed, 0 running, 4 missing" in capsys.readouterr().out and not FOLDER.exists()
    assert cli.main(["run", str(tiny), *MULTIRUN, "--serial", "--quiet"]) == 0
    manifest = read_manifest(FOLDER)
    assert manifest["command_line"] == {"set": [], "sweep": ["params.mu=1,10", "params.M=0,1"]}
    ids = [r["run_id"] for r in manifest["runs"]]
    with xr.open_dataset(FOLDER / f"{ids[0]}.nc") as ds:
        assert ds.attrs["command_line_axes"] == "params.mu=1,10; params.M=0,1"
    # the same command again: the same folder and ids, nothing to run
    assert cli.main(["run", str(tiny), *MULTIRUN, "--serial"]) == 0
    assert "4 already there; nothing to run" in capsys.readouterr().out
    assert [r.run_id for r in load_experiment(tiny, sweeps=MULTIRUN[1::2]).sweep.runs] == ids
    # each folder is one invocation: status and open_sweep see all of its runs, and status lists the others
    assert cli.main(["status", str(FOLDER)]) == 0
    out = capsys.readouterr().out
    assert "4 runs over mu 2 x M 2" in out and "4 completed" in out and "not in this sweep" not in out
    assert "invocation: --sweep params.mu=1,10 --sweep params.M=0,1" in out
    assert "    results/mine/  1 run  (the file as written)" in out
    assert "    results/mine+params.mu=5/  1 run  --set params.mu=5" in out
    assert cli.main(["status", "results/mine"]) == 0
    out = capsys.readouterr().out
    assert "1 run over no axes" in out and "not in this sweep" not in out
    assert f"    {FOLDER}/  4 runs  --sweep params.mu=1,10 --sweep params.M=0,1" in out
    ds = open_sweep(FOLDER)
    assert dict(ds.sizes)["mu"] == 2 and (ds["status"] == "completed").all()
    assert json.loads(open_sweep("results/mine+params.mu=5").attrs["config_json"])["params"]["mu"] == 5.0
    log = [json.loads(line) for line in (FOLDER / "runlog.jsonl").read_text().splitlines()]
    assert {e["event"] for e in log} >= {"sweep-start", "sweep-end"}
    assert next(e for e in log if e["event"] == "sweep-start")["sweeps"] == ["params.mu=1,10", "params.M=0,1"]


def test_a_search_keeps_its_folder_when_its_own_settings_change():
    from angio_sweep.sweep.invocation import folder_name

    assert folder_name("ex", [("explore.bracket", [12.0, 25.0]), ("explore.tol", 0.01)]) == "ex"
    assert folder_name("ex", [("explore.tol", 0.01), ("params.M", 0)]) == "ex+params.M=0"
    assert folder_name("t", [("grid.shape", [32, 32])]).startswith("t+grid.shape=_32,32_-")


def test_open_sweep_opens_an_invocation_by_its_command_line(tiny):
    assert cli.main(["run", str(tiny), *MULTIRUN, "--serial", "--quiet"]) == 0
    ds = open_sweep(tiny, sweeps=MULTIRUN[1::2])
    assert ds.attrs["sweep_folder"] == str(FOLDER.resolve()) and dict(ds.sizes)["M"] == 2
    with pytest.raises(ConfigError, match=r"--sweep params\.mux=1,2: .params\.mux. names no setting"):
        open_sweep(tiny, sweeps=["params.mux=1,2"])
