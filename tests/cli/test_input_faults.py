"""Bad input found before anything is written: non-finite numbers anywhere, files that are not regular
files, names too long for a folder, [explore] searches that cannot measure, bad counts and timeouts,
and result files whose stored experiment text was changed. Each exits 2 naming the file and key."""

from __future__ import annotations

import errno
import math
import os
import threading

import numpy as np
import pytest
from conftest import experiment_text

from angio_sweep.analysis.scalars import CELL_METRICS, RUN_SCALARS, SCALAR_METRICS, saved_times
from angio_sweep.cli import main as cli
from angio_sweep.config.experiment_file import MAX_NAME
from angio_sweep.config.messages import ConfigError
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.runfile import read_run, write_run

TINY = experiment_text()


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def tree(root) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


# --- every float of every section, through the file and through --set ----------------------------------

NON_FINITE = [
    ("vegf.amplitude", "nan", '[vegf]\nkind = "gaussian"\namplitude = nan\nrate = 0.1\ncentre = [50.0, 0.0]\n'),
    ("vegf.centre[1]", "inf", '[vegf]\nkind = "gaussian"\namplitude = 1.0\nrate = 0.1\ncentre = [50.0, inf]\n'),
    ("vegf.slope[0]", "-inf", '[vegf]\nkind = "linear"\nslope = [-inf, 0.0]\n'),
    ("vegf.offset", "nan", '[vegf]\nkind = "linear"\nslope = [1.0, 0.0]\noffset = nan\n'),
    ("cells.position_mean[0]", "nan", "[cells]\nposition_mean = [nan, 0.0]\n"),
    ("cells.polarity_mean[1]", "inf", "[cells]\npolarity_mean = [1.0, inf]\n"),
    ("cells.polarities[0][0]", "nan", "[cells]\ncount = 1\npolarities = [[nan, 1.0]]\npositions = [[1.0, 1.0]]\n"),
    ("cells.positions[0][1]", "inf", "[cells]\ncount = 1\npositions = [[1.0, inf]]\n"),
    ("checks.f_lower", "nan", "[checks]\nf_lower = nan\n"),
    ("checks.f_upper", "inf", "[checks]\nf_upper = inf\n"),
    ("noise.dt_path", "inf", "[noise]\ndt_path = inf\n"),
    ("noise.dt_ref", "nan", "[noise]\ndt_ref = nan\n"),
    ("params.mu", "nan", "[params]\nmu = nan\n"),
    ("stepper.cg_rtol", "nan", '[stepper]\nname = "semi-implicit"\ncg_rtol = nan\n'),
]


@pytest.mark.parametrize(("key", "value", "section"), NON_FINITE, ids=[c[0] for c in NON_FINITE])
def test_a_non_finite_number_in_the_file_is_refused_by_validate_and_run(workdir, capsys, key, value, section):
    path = workdir / "bad.toml"
    path.write_text(TINY + section)
    before = tree(workdir)
    for command in ("validate", "run"):
        assert cli.main([command, str(path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"error: {path}: ") and f"'{key}': expected a finite number" in err, err
    assert tree(workdir) == before, "nothing is written"


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("vegf.amplitude", "nan"),
        ("checks.f_lower", "-inf"),
        ("noise.dt_path", "inf"),
        ("cells.position_mean", "[nan, 0.0]"),
    ],
)
def test_a_non_finite_number_through_set_is_refused(workdir, capsys, key, value):
    path = workdir / "tiny.toml"
    path.write_text(TINY)
    assert cli.main(["run", str(path), "--set", f"{key}={value}"]) == 2
    err = capsys.readouterr().err
    assert "expected a finite number" in err and key.split("[")[0] in err and "--set" in err, err
    assert not (workdir / "results").exists()


def test_inf_stays_allowed_where_it_means_something(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY + "[checks]\nq_max = inf\n")
    assert math.isinf(load_experiment(path).runs[0].checks.q_max)
    path.write_text(TINY + "[checks]\nq_max = nan\n")
    with pytest.raises(ConfigError, match=r"'checks\.q_max'"):
        load_experiment(path)


# --- files that are not regular files -------------------------------------------------------------------


@pytest.mark.parametrize("command", ["validate", "run", "plan"])
def test_a_fifo_as_the_experiment_file_is_refused_without_blocking(workdir, capsys, command):
    fifo = workdir / "exp.toml"
    os.mkfifo(fifo)
    codes = []
    worker = threading.Thread(target=lambda: codes.append(cli.main([command, str(fifo)])), daemon=True)
    worker.start()
    worker.join(timeout=30)
    if worker.is_alive():  # unblock the reader, then fail
        with open(fifo, "w") as fh:
            fh.write("")
        worker.join(timeout=5)
        pytest.fail(f"'{command}' blocked on a FIFO")
    assert codes == [2]
    assert "expected a regular experiment file, got a FIFO" in capsys.readouterr().err
    assert not (workdir / "results").exists()


def test_a_folder_as_the_experiment_file_is_refused(workdir, capsys):
    assert cli.main(["validate", str(workdir)]) == 2
    assert "cannot read experiment file: it is a folder" in capsys.readouterr().err


# --- names ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("length", [MAX_NAME + 1, 300])
def test_a_name_too_long_for_a_folder_is_refused_before_results_is_made(workdir, capsys, length):
    path = workdir / "long.toml"
    path.write_text(TINY.replace('name = "tiny"', f'name = "{"n" * length}"'))
    for command in ("validate", "run"):
        assert cli.main([command, str(path)]) == 2
        assert f"'experiment.name': expected at most {MAX_NAME} characters" in capsys.readouterr().err
    assert not (workdir / "results").exists()


def test_a_name_of_the_longest_length_is_valid(tmp_path):
    path = tmp_path / "long.toml"
    path.write_text(TINY.replace('name = "tiny"', f'name = "{"n" * MAX_NAME}"'))
    assert load_experiment(path).name == "n" * MAX_NAME


# --- [explore]: what the file alone says ------------------------------------------------------------------

EXPLORE = (
    TINY
    + """
[explore]
metric = "mass"
time = 0.02
level = 1.0
key = "params.mu"
bracket = [1.0, 100.0]
tol = 1.0
"""
)


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        (
            'metric = "mass"',
            'metric = "vessel_aera"',
            "'explore.metric': unknown metric 'vessel_aera' (did you mean 'vessel_area'?)",
        ),
        ('metric = "mass"', 'metric = "position"', "'explore.metric': unknown metric 'position'"),
        (
            "time = 0.02",
            "time = 0.015",
            "'explore.time': no field snapshot at t = 0.015 for mass: the runs save one "
            "every output.field_interval = 0.01",
        ),
        (
            'metric = "mass"\ntime = 0.02',
            'metric = "leading_x"\ntime = 0.004',
            "'explore.time': no cell snapshot at t = 0.004 for leading_x",
        ),
    ],
)
def test_an_explore_search_that_cannot_measure_is_refused_before_any_probe(workdir, capsys, old, new, expected):
    path = workdir / "explore.toml"
    path.write_text(EXPLORE.replace(old, new))
    with pytest.raises(ConfigError) as err:
        load_experiment(path)
    assert str(err.value).startswith(str(path)) and expected in str(err.value), str(err.value)
    assert cli.main(["run", str(path)]) == 2
    assert not (workdir / "results").exists(), "no probe was written"


def test_every_scalar_and_saved_time_the_check_knows_is_what_a_run_holds(tmp_path):
    """The names and times the [explore] check accepts are the run file's (a real run, not a copy of the rule)."""
    from angio_sweep.sweep.compute import compute_run

    path = tmp_path / "tiny.toml"
    path.write_text(TINY.replace("cell_interval = 0.01", "cell_interval = 0.004"))
    config = load_experiment(path).runs[0]
    ds = compute_run(config, {})
    one_value = {n for n, v in ds.data_vars.items() if v.dims == ("time",)}
    assert one_value == set(RUN_SCALARS)
    np.testing.assert_array_equal(saved_times(config, "time"), ds["time"].values)
    np.testing.assert_array_equal(saved_times(config, "cell_time"), ds["cell_time"].values)
    from angio_sweep.analysis.metrics import compute_metrics

    metrics = compute_metrics(ds)
    assert {n for n in SCALAR_METRICS if "cell_time" in metrics[n].dims} == set(CELL_METRICS)


# --- counts and timeouts on the command line ---------------------------------------------------------------


@pytest.mark.parametrize("value", ["-5", "0", "nan", "inf", "1"])
def test_a_bad_claim_timeout_is_refused_before_anything_is_written(workdir, capsys, value):
    path = workdir / "tiny.toml"
    path.write_text(TINY)
    assert cli.main(["run", str(path), "--serial", f"--claim-timeout={value}"]) == 2
    assert "--claim-timeout: expected a finite number of seconds >= 4" in capsys.readouterr().err
    assert not (workdir / "results").exists()


@pytest.mark.parametrize("value", ["0", "-5", "1"])
def test_a_bad_resample_count_is_a_clean_error(tmp_path, capsys, value):
    assert cli.main(["sensitivity", str(tmp_path / "nowhere"), f"--resamples={value}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --resamples (num_resamples): expected an integer >= 2") and value in err, err


# --- rerun ---------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rerun")
    path = folder / "tiny.toml"
    path.write_text(TINY)
    assert cli.main(["run", str(path), "--out", str(folder / "out"), "--serial", "--quiet"]) == 0
    (run,) = (folder / "out").glob("*.nc")
    return run


def test_rerun_refuses_a_result_whose_experiment_text_was_changed(result, tmp_path, capsys):
    ds = read_run(result)
    ds.attrs["experiment_file_text"] = ds.attrs["experiment_file_text"].replace("16, 16", "32, 32")
    forged = tmp_path / result.name
    write_run(ds, forged)
    assert cli.main(["rerun", str(forged), "--out", str(tmp_path / "again"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {forged}: its experiment_file_text does not match its experiment_file_sha256")
    assert not (tmp_path / "again").exists()


def test_rerun_keeps_the_texts_digest(result, tmp_path):
    assert cli.main(["rerun", str(result), "--out", str(tmp_path), "--quiet"]) == 0
    again = read_run(tmp_path / result.name).attrs
    assert again["experiment_file_sha256"] == read_run(result).attrs["experiment_file_sha256"]


def test_rerun_out_at_a_file_is_a_clean_error(result, tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    assert cli.main(["rerun", str(result), "--out", str(blocker), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {blocker}: cannot write the new result there") and "choose another --out" in err
    assert blocker.read_text() == "not a folder"


def test_rerun_onto_a_read_only_mount_is_a_clean_error(result, tmp_path, capsys, monkeypatch):
    def read_only(ds, path):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))

    monkeypatch.setattr("angio_sweep.cli.rerun.write_run", read_only)
    assert cli.main(["rerun", str(result), "--out", str(tmp_path / "ro"), "--quiet"]) == 2
    assert f"error: {tmp_path / 'ro'}: cannot write the new result (Read-only file system)" in capsys.readouterr().err
