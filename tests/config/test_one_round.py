"""validate and run report every problem of a file in one round: the header, the sections, the sweep and
the values of its runs, and the command line's --set and --sweep, together."""

from __future__ import annotations

import pytest

from angio_sweep.cli import main as cli

EIGHT = """
[experiment]
name = "bad"
scene = "tumour"
seeed = 1

[params]
mu = -1
M = "one"

[grid]
shape = [16, 16]

[time]
t_end = -0.02

[sweep]
replicate = 2

[[sweep.axes]]
name = "mu2"
key = "params.muu"
values = [1.0, 2.0]

[[sweep.axes]]
name = "D"
key = "params.D"
values = [1.0, -2.0]

[outptu]
x = 1
"""
EXPECTED = [
    "unknown section [outptu] (did you mean [output]?)",
    "unknown key 'experiment.seeed' (did you mean 'seed'?)",
    "unknown key 'sweep.replicate' (did you mean 'replicates'?)",
    "'sweep.axes[0].key': 'params.muu' names no setting: no 'muu' in params (did you mean 'mu'?)",
    "'params.M': expected a number, got 'one'",
    "'params.mu': expected a number in [0, inf), got -1.0",
    "'time.t_end': expected a value > 0.0, got -0.02",
    "'params.D': expected a number in [0, inf), got -2.0 (in the 1 run where D=-2.0)",
]


def _problems(err: str) -> list[str]:
    return [line.removeprefix("  - ") for line in err.splitlines() if line.startswith("  - ")]


@pytest.mark.parametrize("command", ["validate", "run", "plan"])
def test_a_file_with_eight_mistakes_gets_eight_problems_at_once(tmp_path, capsys, command):
    path = tmp_path / "bad.toml"
    path.write_text(EIGHT)
    assert cli.main([command, str(path), *(["--serial"] if command == "run" else [])]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: 8 problems:\n"), err
    problems = _problems(err)
    assert len(problems) == 8
    for expected in EXPECTED:
        assert sum(p.startswith(expected) for p in problems) == 1, (expected, problems)
    assert not (tmp_path / "results").exists()


def test_command_line_problems_come_with_the_files(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(EIGHT)
    args = ["validate", str(path), "--set", "prams.x=2", "--set", "params.chi=1", "--sweep", "params.Q=1,2"]
    assert cli.main(args) == 2
    problems = _problems(capsys.readouterr().err)
    assert len(problems) == 11
    assert problems[0].startswith("--set prams.x: unknown section 'prams' (did you mean 'params'?)")
    assert any(p.startswith("--set params.chi=1: unknown key 'params.chi'") for p in problems)
    assert any(p.startswith("--sweep params.Q=1,2: 'params.Q' names no setting") for p in problems)
    assert not any("(after --set" in p for p in problems)  # only a missing key is blamed on a neighbour


def test_a_study_reports_the_files_other_values_with_its_own(tmp_path, capsys):
    path = tmp_path / "st.toml"
    path.write_text(
        '[experiment]\nname = "st"\nscene = "tumour"\nseeed = 1\n[study]\nkind = "work-precision"\n'
        "budgt = 300.0\n[params]\nmu = -10.0\n[time]\nt_end = 1.0\n[study.reference]\n"
        'stepper = { name = "semi-implicit" }\ndt = 0.000125\ngrid = 64\n[[study.method]]\nlabel = "a"\n'
        'stepper = { name = "semi-implicit" }\ndt = [0.008, -0.004]\ngrid = [16]\n'
    )
    assert cli.main(["validate", str(path)]) == 2
    problems = _problems(capsys.readouterr().err)
    assert len(problems) == 4, problems
    for expected in ("unknown key 'experiment.seeed'", "'study.method[0].dt'", "unknown key 'study.budgt'"):
        assert any(p.startswith(expected) for p in problems), (expected, problems)
    assert "'params.mu': expected a number in [0, inf), got -10.0" in problems


def test_a_search_reports_the_files_other_values_with_its_own(tmp_path, capsys):
    path = tmp_path / "ex.toml"
    path.write_text(
        '[experiment]\nname = "ex"\nscene = "tumuor"\n[explore]\nmetric = "vessel_area"\ntime = 3.0\n'
        'level = 1.0\nkey = "params.muu"\nbracket = [10.0, 100.0]\ntol = 0.05\n[params]\nmu = -10.0\n'
        "[time]\nt_end = 1.0\n"
    )
    assert cli.main(["validate", str(path)]) == 2
    problems = _problems(capsys.readouterr().err)
    assert len(problems) == 4, problems
    assert problems[0].startswith("'experiment.scene': unknown scene 'tumuor' (did you mean 'tumour'?)")
    assert "'explore.time': expected at most time.t_end = 1, got 3" in problems
    assert any(p.startswith("'explore.key': 'params.muu' names no setting") for p in problems)
    assert "'params.mu': expected a number in [0, inf), got -10.0" in problems
