"""The README's commands, run as a user would run them, on tiny grids and short times.

Every fenced block of the README is checked: the set-up commands are the ones
``.ci/run`` runs, the experiment file is the example in docs/examples/ and it
validates and runs, every ``angio-sweep`` line of the bash blocks runs (with
``--set grid.shape=[32,32] --set time.t_end=0.2`` where it accepts overrides),
and the Python block executes against the sweep those commands wrote.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
COMMAND = Path(sys.executable).with_name("angio-sweep")
TINY = ["--set", "grid.shape=[32,32]", "--set", "time.t_end=0.2"]
TAKES_OVERRIDES = ("run", "validate", "plan")
BLOCK = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)
MAX_README_LINES = 200


def blocks(language: str) -> list[str]:
    return [body for lang, body in BLOCK.findall(README.read_text()) if lang == language]


def commands(block: str) -> list[str]:
    """The commands of a bash block, one a line, without their trailing comments."""
    lines = (re.sub(r"\s+#.*$", "", line).strip() for line in block.splitlines())
    return [line for line in lines if line and not line.startswith("#")]


def tiny(command: str) -> list[str]:
    """A README command as argv, on a tiny grid and short time where it takes overrides."""
    argv = shlex.split(command)
    assert argv[0] == "angio-sweep", command
    argv[0] = str(COMMAND)
    if argv[1] in TAKES_OVERRIDES:
        argv += TINY
    if argv[1] == "run":  # the overrides would give the invocation a folder of its own: keep the README's
        argv += ["--serial", "--quiet", "--out", f"results/{Path(argv[2]).stem}"]
    return argv


def run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    done = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
    assert done.returncode == 0, f"{shlex.join(argv)} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    return done


def test_readme_is_short():
    assert len(README.read_text().splitlines()) <= MAX_README_LINES


def test_setup_is_two_commands_and_ci_runs_the_same_test_command():
    setup = commands(blocks("bash")[0])
    assert len(setup) == 2
    install, test = setup
    assert install.startswith('python3 -m venv .venv && .venv/bin/pip install -e ".[test]"')
    assert install.endswith(".venv/bin/angio-sweep run experiments/tumour.toml")
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test in [line.strip() for line in ci], f"{test!r} is not a line of .ci/run"
    assert any("sphinx-build -W" in line for line in ci), ".ci/run does not build the docs with -W"


def test_the_experiment_block_is_the_example_file():
    (toml,) = blocks("toml")
    assert toml == (ROOT / "docs" / "examples" / "first-sweep.toml").read_text()


@pytest.mark.slow
def test_readme_commands_and_python_run(tmp_path):
    """Set-up's main job, the first run, the first sweep, the Python block and the tutorial's analysis."""
    (tmp_path / "experiments").symlink_to(ROOT / "experiments")
    main_job = commands(blocks("bash")[0])[0].split("&& .venv/bin/")[-1]
    run(tiny(main_job), tmp_path)
    assert list((tmp_path / "results" / "tumour").glob("*.nc"))

    (tmp_path / "first-sweep.toml").write_text(blocks("toml")[0])
    for block in blocks("bash")[1:]:
        for command in commands(block):
            if command.startswith("angio-sweep"):
                run(tiny(command), tmp_path)
    assert len(list((tmp_path / "results" / "first-sweep").glob("*.nc"))) == 24
    assert list((tmp_path / "results" / "first-sweep" / "figures").glob("*.png"))

    (python,) = blocks("python")
    small = python.replace("[128, 128]", "[32, 32]").replace('"t_end": 10.0', '"t_end": 0.2')
    assert small != python
    cwd = Path.cwd()
    os.chdir(tmp_path)
    try:
        exec(compile(small, "README.md", "exec"), {"__name__": "readme"})
    finally:
        os.chdir(cwd)
    assert (tmp_path / "first-sweep.png").stat().st_size > 0

    # the first-sweep tutorial's analysis script, on the same folder
    example = ROOT / "docs" / "examples" / "first_sweep_analysis.py"
    done = subprocess.run([sys.executable, str(example)], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "completed    24" in done.stdout


def test_every_relative_link_and_image_exists():
    targets = re.findall(r"\]\(([^)#\s]+)\)", README.read_text())
    local = [t for t in targets if "://" not in t]
    assert local, "no links into the docs"
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, missing
