"""cli: the angio-sweep command's output and exit codes, and that bad input never writes anything."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import xarray as xr

from angio_sweep.cli import main as cli  # the module
from angio_sweep.cli import registry
from angio_sweep.config.scenes import SCENES
from angio_sweep.model.params import PARAMS
from angio_sweep.sweep import runfile
from angio_sweep.sweep.runfile import read_run

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
HEADER = '[experiment]\nname = "bad"\nscene = "tumour"\n'


def test_quick_file_runs_and_reads_back_identical(tmp_path, monkeypatch, capsys):
    written = {}

    def capture(ds, path):
        path = real_write(ds, path)
        written["ds"] = ds.copy(deep=True)  # as written: with its attribute digest
        return path

    real_write = runfile.write_run
    monkeypatch.setattr("angio_sweep.sweep.runner.write_run", capture)
    assert cli.main(["run", str(EXPERIMENTS / "quick.toml"), "--out", str(tmp_path)]) == 0
    header, line, summary = capsys.readouterr().out.splitlines()
    (path,) = tmp_path.glob("*.nc")
    assert header.startswith(f"sweep quick: 1 run (a single run) -> {tmp_path}/; 0 already there; 1 to run serially")
    counter, status, wall, unit, rid, label, bar = line.split()[:7]
    assert (counter, status, unit, rid, label, bar) == ("[1/1]", "completed", "s", path.stem, "-", "|")
    assert float(wall) > 0 and "done 1, failed 0, remaining 0" in line
    assert summary == f"{tmp_path}/: 1 completed"
    xr.testing.assert_identical(read_run(path), written["ds"])

    assert cli.main(["run", str(EXPERIMENTS / "quick.toml"), "--out", str(tmp_path)]) == 0
    assert "1 already there; nothing to run" in capsys.readouterr().out

    assert cli.main(["show", str(path)]) == 0
    shown = capsys.readouterr().out
    assert "Dimensions" in shown and "status                completed" in shown


def test_failed_run_exits_1_and_says_why(tmp_path, capsys):
    bad = tmp_path / "fails.toml"
    bad.write_text(
        HEADER + "[grid]\nshape = [16, 16]\n[time]\nt_end = 0.02\n"
        "[output]\nfield_interval = 0.01\ncell_interval = 0.01\n"
        "[params]\nmu = 100.0\n[checks]\nf_lower = 0.999\n"
    )
    assert cli.main(["run", str(bad), "--out", str(tmp_path / "out")]) == 1
    out = capsys.readouterr().out
    assert " failed " in out and "outside [0.999, 1.5]" in out
    assert len(list((tmp_path / "out").glob("*.nc"))) == 1
    assert cli.main(["run", str(bad), "--out", str(tmp_path / "out")]) == 1  # kept, still a failed sweep
    assert "1 already there (1 failed, kept); nothing to run" in capsys.readouterr().out


def test_validate_prints_runs_and_resolved_config(capsys):
    assert cli.main(["validate", str(EXPERIMENTS / "tumour.toml")]) == 0
    out = capsys.readouterr().out
    assert "valid, 1 run" in out
    for text in ("shape = [256, 256]", "dt = 0.002", "15000 steps", "kind = gaussian", "semi-implicit"):
        assert text in out


def test_validate_prints_the_memory_estimate_of_each_run_class(tmp_path, capsys):
    path = tmp_path / "grids.toml"
    path.write_text(
        HEADER + '[[sweep.axes]]\nname = "n"\nkey = "grid.shape"\nvalues = [[64, 64], [512, 512]]\n'
        "labels = [64, 512]\n[sweep]\nreplicates = 2\n"
    )
    assert cli.main(["validate", str(path)]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("  memory")]
    assert len(lines) == 2  # one per grid, not one per run
    assert re.fullmatch(
        r"  memory   about 0\.345 GiB per run \(64 x 64 grid, 31 snapshots of f\); [0-9.]+ [GT]iB of memory is "
        r"available \((the physical memory|the memory limit of the control group|ANGIO_SWEEP_MEMORY_GIB = .*)\)",
        lines[0],
    ), lines[0]
    assert lines[1].startswith("  memory   about 0.551 GiB per run (512 x 512 grid, 31 snapshots of f)")


def test_params_and_scenes(capsys):
    assert cli.main(["params"]) == 0
    table = capsys.readouterr().out
    assert all(name in table for name in PARAMS)
    # the default ranges of sampling designs are listed (the README points here for them)
    rows = {line.split()[0]: line for line in table.splitlines()}
    assert "sampling" in rows["name"] and " 1..100 " in rows["mu"] and " 5..20 " in rows["a1"]
    assert cli.main(["scenes"]) == 0
    listing = capsys.readouterr().out
    for name, scene in SCENES.items():
        assert f"{name}" in listing and scene["description"] in listing


@pytest.mark.parametrize("argv", [["--help"], *([name, "--help"] for name in registry.COMMANDS)], ids=str)
def test_help_says_what_each_command_does(argv, capsys):
    assert cli.main(argv) == 0
    out = " ".join(capsys.readouterr().out.split())
    description = registry.COMMANDS[argv[0]].description if len(argv) == 2 else "Simulate a multicellular model"
    assert description in out


def test_usage_error_exits_2(capsys):
    assert cli.main(["frobnicate"]) == 2
    assert "invalid choice" in capsys.readouterr().err


def test_show_of_a_non_result_file_exits_2(tmp_path, capsys):
    junk = tmp_path / "junk.nc"
    junk.write_text("no")
    assert cli.main(["show", str(junk)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "junk.nc" in err


# --- invalid experiment files --------------------------------------------------------

# (case id, file text or None for a missing file, substrings the error must contain besides the file name)
MALFORMED = [
    ("syntax", HEADER + "[time]\ndt = = 0.002\n", ["TOML syntax error", "line 5", "dt = = 0.002"]),
    ("unknown-section", HEADER + "[parmas]\nmu = 1.0\n", ["unknown section [parmas]", "did you mean [params]?"]),
    ("param-mue", HEADER + "[params]\nmue = 100\n", ["unknown key 'params.mue'", "did you mean 'mu'?"]),
    ("param-mu_", HEADER + "[params]\nmu_ = 100\n", ["unknown key 'params.mu_'", "did you mean 'mu'?"]),
    ("dt-string", HEADER + '[time]\ndt = "0.002"\n', ["'time.dt'", "number", "'0.002'"]),
    ("dt-negative", HEADER + "[time]\ndt = -0.002\n", ["'time.dt': expected a value > 0", "got -0.002"]),
    ("grid-too-small", HEADER + "[grid]\nshape = [2, 2]\n", ["'grid.shape[0]': expected an integer >= 4, got 2"]),
    ("grid-float", HEADER + "[grid]\nshape = [256.0, 256]\n", ["'grid.shape[0]'", "integer", "256.0"]),
    (
        "unknown-scene",
        HEADER.replace('"tumour"', '"tumor"'),
        ["'experiment.scene'", "unknown scene 'tumor'", "did you mean 'tumour'?", "collision, sprouting, tumour"],
    ),
    ("missing-name", '[experiment]\nscene = "tumour"\n', ["'experiment.name' is required"]),
    ("name-slash", HEADER.replace('"bad"', '"runs/bad"'), ["'experiment.name'", "'runs/bad'", "no '/'"]),
    ("cells-count-0", HEADER + "[cells]\ncount = 0\n", ["'cells.count': expected a value >= 1, got 0"]),
    (
        "vegf-kind",
        HEADER + '[vegf]\nkind = "exponential"\n',
        ["'vegf.kind': unknown kind 'exponential'; expected one of: none, linear, gaussian"],
    ),
    (
        "pointwise-with-M1",
        HEADER + '[params]\nM = 1.0\n[stepper]\nname = "pointwise-exact"\n',
        ["stepper.name", "pointwise-exact", "params.M = 1.0"],
    ),
    ("seed-string", HEADER + 'seed = "0"\n', ["'experiment.seed'", "integer", "'0'"]),
    ("no-experiment", "[params]\nmu = 1.0\n", ["missing section [experiment]"]),
    ("sweep-guessed", HEADER + "[sweep]\nmu = [1.0, 10.0]\n", ["unknown key 'sweep.mu'", "axes, replicates"]),
    (
        "interval",
        HEADER + "[output]\nfield_interval = 0.003\n",
        ["'output.field_interval': expected a whole multiple of time.dt = 0.002, got 0.003"],
    ),
    ("missing-file", None, ["experiment file not found"]),
    ("unreadable-path", "<dir>", ["cannot read experiment file"]),
    ("not-utf8", b'[experiment]\nname = "\xff"\n', ["not UTF-8"]),
    ("key-in-wrong-table", HEADER + "params = 3\n", ["unknown key 'experiment.params'"]),
    ("params-scalar", "params = 3\n" + HEADER, ["'params' must be a table"]),
    (
        "stepper-tag-path",
        HEADER + '[stepper]\nname = "semi-implicit"\ncg_tol = 1e-9\n',
        ["unknown key 'stepper.cg_tol' (did you mean 'cg_rtol'?)"],
    ),
    (
        "stepper-name",
        HEADER + '[stepper]\nname = "implicit"\n',
        ["'stepper.name': unknown name 'implicit'", "auto, semi-implicit, pointwise-exact, pypde"],
    ),
    ("vegf-tag-path", HEADER + '[vegf]\namplitude = "big"\n', ["'vegf.amplitude': expected a number, got 'big'"]),
    (
        "unstable-dt",
        HEADER + '[stepper]\nname = "pypde"\nsolver = "euler"\n',
        [
            "'stepper.substeps'",
            "256 x 256 grid",
            "largest stable field dt at H = 1: 4.5e-05",
            "substeps >= 45",
            "allow_unstable",
        ],
    ),
    ("mu-negative", HEADER + "[params]\nmu = -1.0\n", ["'params.mu': expected a number in [0, inf), got -1.0"]),
    ("alpha-range", HEADER + "[params]\nalpha = 2.0\n", ["'params.alpha': expected a number in [0, 1], got 2.0"]),
    ("bool-number", HEADER + "[params]\nmu = true\n", ["'params.mu': expected a number, got True"]),
    (
        "domain-reversed",
        HEADER + "[grid]\ndomain = [[50.0, 0.0], [-25.0, 25.0]]\n",
        ["'grid.domain[0]': expected [lo, hi] with finite lo < hi, got [50.0, 0.0]"],
    ),
    ("t-end-steps", HEADER + "[time]\nt_end = 0.003\n", ["'time.t_end': expected a whole number of steps"]),
    (
        "slope-dims",
        HEADER + '[vegf]\nkind = "linear"\nslope = [1.0]\n',
        ["'vegf.slope': expected 2 entries (one per grid axis), got 1"],
    ),
    ("sweep-not-table", "sweep = 3\n" + HEADER, ["'sweep' must be a table"]),
    (
        "axis-params-not-table",
        HEADER + '[[sweep.axes]]\nname = "p"\nkey = "params"\nvalues = [3, 4]\n',
        ["'params': expected a table, got 3 (in the 1 run where p=3)"],
    ),
    ("sweep-empty", HEADER + "[sweep]\n", ["'sweep': expected at least one axis"]),
    (
        "axis-empty-values",
        HEADER + '[[sweep.axes]]\nname = "mu"\nkey = "params.mu"\nvalues = []\n',
        ["'sweep.axes[0].values': expected at least one value, got an empty list"],
    ),
    (
        "axis-misspelled-key",
        HEADER + '[[sweep.axes]]\nname = "mu"\nkey = "params.mue"\nvalues = [1.0]\n',
        ["'sweep.axes[0].key': 'params.mue' names no setting", "did you mean 'mu'?"],
    ),
    (
        "axis-section-key",
        HEADER + '[[sweep.axes]]\nname = "mu"\nkey = "parms.mu"\nvalues = [1.0]\n',
        ["'parms.mu' names no setting", "did you mean 'params'?"],
    ),
    (
        "axis-unknown-field",
        HEADER + '[[sweep.axes]]\nname = "mu"\nkey = "params.mu"\nvalue = [1.0]\n',
        ["unknown key 'sweep.axes[0].value' (did you mean 'values'?)"],
    ),
    (
        "axis-no-name",
        HEADER + '[[sweep.axes]]\nkey = "params.mu"\nvalues = [1.0]\n',
        ["'sweep.axes[0].name' is required"],
    ),
    (
        "axis-reserved-name",
        HEADER + '[[sweep.axes]]\nname = "time"\nkey = "params.mu"\nvalues = [1.0]\n',
        ["'sweep.axes[0].name': 'time' is taken by the dataset"],
    ),
    (
        "axis-duplicate-values",
        HEADER + '[[sweep.axes]]\nname = "mu"\nkey = "params.mu"\nvalues = [1.0, 1.0]\n',
        ["'sweep.axes[0].values[1]': expected distinct values", "duplicate runs"],
    ),
    (
        "axis-bad-value",
        HEADER + '[[sweep.axes]]\nname = "mu"\nkey = "params.mu"\nvalues = [1.0, -5.0]\n',
        ["'params.mu': expected a number in [0, inf), got -5.0 (in the 1 run where mu=-5.0)"],
    ),
    (
        "axis-tables-unlabelled",
        HEADER + '[[sweep.axes]]\nname = "v"\nkey = "vegf"\n'
        'values = [{kind = "linear", slope = [1.0, 0.0]}, {kind = "linear", slope = [2.0, 0.0]}]\n',
        ["'sweep.axes[0].labels' is required"],
    ),
    (
        "axis-labels-count",
        HEADER + '[[sweep.axes]]\nname = "mu"\nkey = "params.mu"\nvalues = [1.0, 2.0]\nlabels = ["a"]\n',
        ["'sweep.axes[0].labels': expected 2 labels (one per value), got 1"],
    ),
    (
        "axes-conflict",
        HEADER + '[[sweep.axes]]\nname = "v"\nkey = "vegf"\nvalues = [{kind = "none"}]\n'
        '[[sweep.axes]]\nname = "amp"\nkey = "vegf.amplitude"\nvalues = [1.0, 2.0]\n',
        ["axes 'v' and 'amp' conflict: both set 'vegf'"],
    ),
    (
        "axes-same-name",
        HEADER + '[[sweep.axes]]\nname = "mu"\nkey = "params.mu"\nvalues = [1.0]\n'
        '[[sweep.axes]]\nname = "mu"\nkey = "params.M"\nvalues = [1.0]\n',
        ["'sweep.axes[1].name': expected a name not used by another axis"],
    ),
    (
        "zip-length",
        HEADER + '[[sweep.axes]]\nname = "g"\nkeys = ["grid.shape", "time.dt"]\n'
        'values = [[[32, 32]]]\nlabels = ["a"]\n',
        ["'sweep.axes[0].values[0]': expected a list of 2 values"],
    ),
    (
        "axis-seed-key",
        HEADER + '[[sweep.axes]]\nname = "s"\nkey = "seed"\nvalues = [1, 2]\n',
        ["'seed' cannot be swept", "sweep.replicates"],
    ),
    (
        "replicates-zero",
        HEADER + "[sweep]\nreplicates = 0\n",
        ["'sweep.replicates': expected an integer in [1, 100000], got 0"],
    ),
    (
        "replicates-and-seeds",
        HEADER + "[sweep]\nreplicates = 2\nseeds = [0, 1]\n",
        ["expected one of 'replicates' or 'seeds', got both"],
    ),
    (
        "duplicate-runs",
        HEADER + '[params]\nM = 0.0\n[[sweep.axes]]\nname = "cg"\nkey = "stepper.cg_rtol"\nvalues = [1e-9, 1e-10]\n',
        ["duplicate runs: cg=1e-09 and cg=1e-10 resolve to the same configuration"],
    ),
    (
        "axis-value-not-a-section",
        HEADER + '[[sweep.axes]]\nname = "m"\nkey = "params.mu.x"\nvalues = [1.0]\n',
        ["'params.mu' is a value, not a section"],
    ),
    # issue 11, inputs and faults: limits on what a file may hold, checked before parsing or validation
    (
        "nested-arrays-recursion",
        HEADER + "[params]\nmu = " + "[" * 3000 + "]" * 3000 + "\n",
        ["experiment file nests arrays or tables more than 32 levels deep; the limit is 32"],
    ),
    (
        "nested-inline-tables-recursion",
        HEADER + "[params]\nmu = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n",
        ["experiment file nests arrays or tables more than 32 levels deep"],
    ),
    (
        "nested-arrays-40",
        HEADER + "[params]\nmu = " + "[" * 40 + "]" * 40 + "\n",
        ["experiment file nests arrays or tables more than 32 levels deep"],
    ),
    (
        "file-too-large",
        HEADER + "[params]\n" + "".join(f"junk{i} = {i}\n" for i in range(90_000)),
        ["experiment file too large: ", " bytes; the limit is 1048576 bytes (1 MiB), checked before parsing"],
    ),
    (
        "description-too-long",
        HEADER + 'description = "' + "x" * 2001 + '"\n',
        ["'experiment.description': expected at most 2000 characters, got 2001"],
    ),
    (
        "seed-past-int64",
        HEADER + "seed = 9223372036854775808\n",
        ["'experiment.seed': expected an integer with 0 <= seed < 2**63", "got 9223372036854775808"],
    ),
    ("seed-huge", HEADER + "seed = 123456789012345678901234567890\n", ["'experiment.seed'", "2**63"]),
    (
        "sweep-seeds-past-int64",
        HEADER + "[sweep]\nseeds = [0, 9223372036854775808]\n",
        ["'sweep.seeds': expected a non-empty list of integers with 0 <= seed < 2**63"],
    ),
    (
        "replicates-past-int64",
        HEADER + "seed = 9223372036854775806\n[sweep]\nreplicates = 3\n",
        [
            "'sweep.replicates': the seeds experiment.seed + 0 .. 2 = 9223372036854775806 .. 9223372036854775808 "
            "must stay below 2**63"
        ],
    ),
    (
        "replicates-huge",
        HEADER + "[sweep]\nreplicates = 1000000000000000000\n",
        ["'sweep.replicates': expected an integer in [1, 100000], got 1000000000000000000"],
    ),
    (
        "grid-beyond-memory",
        HEADER + "[grid]\nshape = [100000, 100000]\n",
        [
            "'grid.shape': a run on a 100000 x 100000 grid, 31 snapshots of f needs about 7.79 TiB of memory "
            "(about 360 bytes per grid point, plus 16 per point per kept field snapshot), and ",
            "GiB is available (",
        ],
    ),
    (
        "sweep-zip",
        HEADER + '[[sweep.zip]]\nname = "g"\nkeys = ["grid.shape", "time.dt"]\n'
        'values = [[[32, 32], 0.002]]\nlabels = ["a"]\n',
        ["unknown key 'sweep.zip'", "zipped axes are [[sweep.axes]] with keys = [...]"],
    ),
]


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_mtime_ns, p.stat().st_size) for p in sorted(root.rglob("*"))}


@pytest.fixture
def workdir(tmp_path, monkeypatch) -> Path:
    """A current directory with an existing results/ tree, including an older result of 'bad'."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results" / "bad").mkdir(parents=True)
    (tmp_path / "results" / "README.md").write_text("runs land here")
    (tmp_path / "results" / "bad" / "0123456789abcdef.nc").write_bytes(b"older result")
    return tmp_path


@pytest.mark.parametrize(("case", "text", "expected"), MALFORMED, ids=[case for case, _, _ in MALFORMED])
@pytest.mark.parametrize("command", ["run", "validate"])
def test_malformed_file_exits_2_names_file_and_key_writes_nothing(workdir, capsys, command, case, text, expected):
    path = workdir / f"{case}.toml"
    if text == "<dir>":
        path.mkdir()
    elif isinstance(text, bytes):
        path.write_bytes(text)
    elif text is not None:
        path.write_text(text)
    before = _tree(workdir / "results")
    assert cli.main([command, str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith(f"error: {path}: ")
    assert "Traceback" not in captured.err
    for piece in expected:
        assert piece in captured.err, f"{piece!r} not in {captured.err!r}"
    assert _tree(workdir / "results") == before


def test_invalid_file_through_the_installed_command(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(HEADER + "[params]\nmue = 100\n")
    command = Path(sys.executable).parent / "angio-sweep"
    done = subprocess.run([str(command), "validate", str(bad)], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr.startswith(f"error: {bad}: unknown key 'params.mue' (did you mean 'mu'?)")
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "results").exists()


def test_unwritable_output_folder_exits_2_before_running(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(
        "angio_sweep.simulation.simulate.run", lambda config: pytest.fail("ran despite no output folder")
    )
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    assert cli.main(["run", str(EXPERIMENTS / "quick.toml"), "--out", str(blocker / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: cannot write results:") and "file/out" in err
