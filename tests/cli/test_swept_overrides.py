"""cli: --set on a key the sweep varies is refused, and a file's own bad value at a swept key is reported."""

from __future__ import annotations

import pytest

from angio_sweep.cli import main as cli

TINY = '[experiment]\nname = "mine"\nscene = "tumour"\n[grid]\nshape = [16, 16]\n[time]\nt_end = 0.02\n'
AXIS = '[[sweep.axes]]\nname = "mu"\nkey = "params.mu"\nvalues = [1.0, 10.0, 100.0]\n'
ZIPPED = (
    '[[sweep.axes]]\nname = "grid"\nkeys = ["grid.shape", "time.dt"]\n'
    'values = [[[16, 16], 0.002], [[24, 24], 0.001]]\nlabels = ["16", "24"]\n'
)
SECTION = (
    '[[sweep.axes]]\nname = "vegf"\nkey = "vegf"\nvalues = [{kind = "none"}, '
    '{kind = "linear", slope = [100.0, 0.0]}]\nlabels = ["none", "linear"]\n'
)
DESIGN = '[sweep]\ndesign = "lhs"\nsamples = 2\n[[sweep.ranges]]\nkey = "params.mu"\nbounds = [1.0, 10.0]\n'


def _file(tmp_path, text):
    path = tmp_path / "mine.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("sweep", "override", "expected", "change"),
    [
        (
            AXIS,
            "params.mu=5",
            "--set params.mu=5: 'params.mu' is swept by axis 'mu' (sweep.axes[0]: 1.0, 10.0, 100.0)",
            "--set sweep.axes[0].values=[...]",
        ),
        (
            ZIPPED,
            "time.dt=0.001",
            "--set time.dt=0.001: 'time.dt' is swept by zipped axis 'grid' (sweep.axes[0]: 16, 24)",
            "--set sweep.axes[0].values=[...] --set sweep.axes[0].labels=[...]",
        ),
        (
            SECTION,
            "vegf.slope=[1.0, 0.0]",
            "'vegf.slope' (part of 'vegf') is swept by axis 'vegf' (sweep.axes[0]: none, ",
            "--set sweep.axes[0].values=[...] --set sweep.axes[0].labels=[...]",
        ),
        (
            DESIGN,
            "params.mu=5",
            "'params.mu' is sampled by the sweep's lhs design (sweep.ranges[0])",
            "--set sweep.ranges[0].bounds=[LOW, HIGH]",
        ),
    ],
    ids=["axis", "zipped", "section", "design"],
)
@pytest.mark.parametrize("command", ["run", "validate"])
def test_set_on_a_swept_key_is_an_error_naming_the_axis(tmp_path, capsys, sweep, override, expected, change, command):
    path = _file(tmp_path, TINY + sweep)
    out = tmp_path / "out"
    extra = ["--dry-run", "--out", str(out)] if command == "run" else []
    assert cli.main([command, str(path), "--set", override, *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: command line: ") and expected in err, err
    assert f"replaces it in every run; to run other values, use {change} or edit mine.toml" in err
    assert not out.exists()


def test_set_on_a_key_no_axis_varies_still_applies(tmp_path, capsys):
    path = _file(tmp_path, TINY + AXIS)
    assert cli.main(["validate", str(path), "--set", "params.M=0"]) == 0
    assert "params   M = 0.0, mu = 1.0" in capsys.readouterr().out


def test_set_replaces_an_axis_values_by_its_index(tmp_path, capsys):
    path = _file(tmp_path, TINY + AXIS)
    assert cli.main(["validate", str(path)]) == 0
    before = capsys.readouterr().out
    assert cli.main(["validate", str(path), "--set", "sweep.axes[0].values=[5.0]"]) == 0
    after = capsys.readouterr().out
    assert "valid, 1 run " in after and "axis mu       (1) params.mu: 5" in after and "mu = 5.0" in after
    assert cli.main(["validate", str(path), "--set", "sweep.axes[0].values[1]=7.0"]) == 0
    assert "params.mu: 1, 7, 100" in capsys.readouterr().out
    ids = [line.split()[3] for line in before.splitlines() if line.startswith("run ")]
    assert len(ids) == 3 and ids[0] not in after


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("sweep.axes[1].values=[5]", "'sweep.axes' has 1 item(s) in the file, [0] to [0]; no item [1]"),
        ("params.mu[0]=5", "'params.mu' is not a list in the file, so it has no item [0]"),
        ("sweep.axes[0].values[3]=5", "'sweep.axes[0].values' has 3 item(s) in the file, [0] to [2]; no item [3]"),
    ],
)
def test_set_on_a_missing_list_item_says_what_is_there(tmp_path, capsys, override, expected):
    path = _file(tmp_path, TINY + AXIS)
    assert cli.main(["validate", str(path), "--set", override]) == 2
    err = capsys.readouterr().err
    assert f"error: command line: --set {override.split('=')[0]}: {expected}" in err, err


@pytest.mark.parametrize(
    ("sweep", "by"),
    [(AXIS, "swept by axis 'mu'"), (DESIGN, "sampled by the sweep's lhs design")],
    ids=["axis", "design"],
)
def test_a_bad_file_value_at_a_swept_key_is_reported(tmp_path, capsys, sweep, by):
    path = _file(tmp_path, TINY + '[params]\nmu = "ten"\n' + sweep)
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"'params.mu': expected a number, got 'ten': the file's own value, {by}" in err, err


def test_a_bad_file_value_is_reported_beside_the_sweeps_own_problems(tmp_path, capsys):
    path = _file(tmp_path, TINY + '[params]\nmu = "ten"\nM = -1.0\n' + AXIS)
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "'params.mu': expected a number, got 'ten'" in err and "'params.M': expected a number in [0, inf)" in err


EXPLORE = (
    '[explore]\nmetric = "vessel_area"\ntime = 0.02\nlevel = 1.0\nkey = "params.mu"\nbracket = [10.0, 100.0]\n'
    'tol = 0.05\n[[explore.over]]\nkey = "params.M"\nvalues = [1.0]\n'
)


@pytest.mark.parametrize(
    ("override", "expected", "change"),
    [
        (
            "params.mu=5",
            "--set params.mu=5: 'params.mu' is searched by [explore] (explore.key, bracket [10.0, 100.0])",
            "--set explore.bracket=[LOW, HIGH]",
        ),
        (
            "params.M=0",
            "--set params.M=0: 'params.M' is set per search by [explore] (explore.over[0]: 1.0)",
            "--set 'explore.over[0].values=[...]'",
        ),
    ],
    ids=["searched", "over"],
)
def test_set_on_a_key_a_search_sets_is_an_error_naming_the_search(tmp_path, capsys, override, expected, change):
    path = _file(tmp_path, TINY + EXPLORE)
    assert cli.main(["validate", str(path), "--set", override]) == 2
    err = capsys.readouterr().err
    assert expected in err and f"to run other values, use {change} or edit mine.toml" in err, err


def test_set_on_a_key_a_study_sets_names_the_set(capsys):
    from pathlib import Path

    study = Path(__file__).resolve().parents[2] / "experiments" / "wp-quick.toml"
    for override, expected in (
        ("stepper.name=semi-implicit", "--set stepper.name=\"semi-implicit\": 'stepper': a study compares steppers"),
        ("time.dt=0.001", "--set time.dt=0.001: 'time.dt': a study varies dt: set it per method"),
        ("grid.shape=[32,32]", "--set grid.shape=[32, 32]: 'grid.shape': a study varies the grid"),
    ):
        assert cli.main(["validate", str(study), "--set", override]) == 2
        assert expected in capsys.readouterr().err


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        (
            "sweep.axes[0].values=[1.0, -5.0]",
            "--set sweep.axes[0].values=[1.0, -5.0]: 'params.mu': expected a number in",
        ),
        ('sweep.axes[0].values[1]="x"', "--set sweep.axes[0].values[1]=\"x\": 'params.mu': expected a number, got 'x'"),
    ],
)
def test_a_bad_value_given_by_index_names_the_set(tmp_path, capsys, override, expected):
    path = _file(tmp_path, TINY + AXIS)
    assert cli.main(["validate", str(path), "--set", override]) == 2
    assert expected in capsys.readouterr().err
