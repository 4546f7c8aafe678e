"""Files opened first in a separate process (``sweep.probe``): a file whose opening crashes or hangs the
netCDF library is named as damaged, never opened here; a folder pays one child's start, once."""

from __future__ import annotations

import os
import re
import shutil
import warnings
from pathlib import Path

import pytest
from conftest import experiment_text

from angio_sweep.api import open_sweep
from angio_sweep.cli import main as cli
from angio_sweep.sweep import probe
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.folder import read_manifest
from angio_sweep.sweep.folder_errors import CorruptFileError, CorruptRunWarning
from angio_sweep.sweep.index import INDEX
from angio_sweep.sweep.runfile import check_run, open_run, read_run, run_path
from angio_sweep.sweep.runner import SweepOptions, run_sweep

# a child that crashes on the files named in ANGIO_TEST_CRASH and hangs on those in ANGIO_TEST_HANG, as
# some damaged files make the netCDF library do; it says "ok" of every other file (the parent opens them)
FAKE_CHILD = """
import json, os, signal, sys, time
crash = set(os.environ.get("ANGIO_TEST_CRASH", "").split(","))
hang = set(os.environ.get("ANGIO_TEST_HANG", "").split(","))
print("ready", flush=True)
for i, line in enumerate(sys.stdin):
    path, data = json.loads(line)
    print("start", i, flush=True)
    if os.path.basename(path) in crash:
        os.kill(os.getpid(), signal.SIGSEGV)
    if os.path.basename(path) in hang:
        time.sleep(60)
    print("ok", i, flush=True)
"""


@pytest.fixture
def fake_child(tmp_path, monkeypatch):
    """The probe's child replaced by ``FAKE_CHILD``; returns a function naming the files to crash or hang on."""
    script = tmp_path / "fake_child.py"
    script.write_text(FAKE_CHILD)
    monkeypatch.setattr(probe, "_CHILD", script)
    monkeypatch.setattr(probe, "FILE_TIMEOUT", 1.0)
    monkeypatch.setattr(probe, "_known", {})
    monkeypatch.setattr(probe, "_unavailable", [])

    def damage(crash=(), hang=()):
        monkeypatch.setenv("ANGIO_TEST_CRASH", ",".join(Path(p).name for p in crash))
        monkeypatch.setenv("ANGIO_TEST_HANG", ",".join(Path(p).name for p in hang))

    return damage


@pytest.fixture(scope="module")
def complete(tmp_path_factory):
    """A complete 3-run sweep folder; tests copy it."""
    base = tmp_path_factory.mktemp("probe")
    path = base / "tiny.toml"
    path.write_text(experiment_text(axes=(("mu", "params.mu", [1.0, 10.0, 100.0]),)))
    run_sweep(load_experiment(path), SweepOptions(out_dir=base / "out", mode="serial", quiet=True))
    return path, base / "out"


def unindexed_copy(complete, tmp_path: Path) -> tuple[Path, Path, list[Path]]:
    """A copy of the folder without its index (as copied by hand): every file must be looked at again."""
    path, folder = complete
    copy = tmp_path / "out"
    shutil.copytree(folder, copy)
    (copy / INDEX).unlink()
    return path, copy, [run_path(copy, r["run_id"]) for r in read_manifest(copy)["runs"]]


def new_process(monkeypatch) -> None:
    """What this process knows of files forgotten, as in a new command."""
    monkeypatch.setattr(probe, "_known", {})


def test_a_crash_or_a_hang_names_the_file_and_the_other_files_are_looked_at_by_a_new_child(tmp_path, fake_child):
    files = [tmp_path / f"{name}.nc" for name in ("a", "crash", "c", "hang", "e")]
    for f in files:
        f.write_bytes(b"not read by the fake child")
    fake_child(crash=[files[1]], hang=[files[3]])
    before = probe.spawned
    assert probe.check(files[0]) is False  # metadata only: the caller reads the data itself
    assert probe.spawned - before == 2  # one child for the folder (a, c, crash), a new one after the crash (e, hang)
    with pytest.raises(probe.UnsafeFile, match=r"crashes the netCDF library \(SIGSEGV, in a separate process\)"):
        probe.check(files[1])
    with pytest.raises(probe.UnsafeFile, match=r"did not finish within 1 s"):
        probe.check(files[3])
    for f in (files[2], files[4]):
        probe.check(f)
    assert probe.spawned - before == 2  # every verdict was known from the one look at the folder
    os.utime(files[1], ns=(1, 1))  # another version of the file: looked at again
    with pytest.raises(probe.UnsafeFile):
        probe.check(files[1])
    assert probe.spawned - before == 3


def test_the_real_child_reads_a_run_file_whole_and_reports_a_damaged_one_as_a_clean_error(complete, tmp_path):
    good = tmp_path / "good.nc"
    shutil.copy(next(complete[1].glob("*.nc")), good)
    garbage = tmp_path / "garbage.nc"
    garbage.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 8)
    assert probe.check(good, data=True) is True  # read whole by the child: not again here
    assert probe.check(garbage, data=True) is False  # a clean error: this process meets it again, cleanly
    with pytest.raises(CorruptFileError, match=re.escape(str(garbage))):
        read_run(garbage)
    assert check_run(good)["status"] == "completed"


def test_a_file_that_crashes_the_library_is_corrupt_everywhere_and_run_computes_it_again(
    complete, tmp_path, fake_child, capsys, monkeypatch
):
    path, folder, files = unindexed_copy(complete, tmp_path)
    bad = files[0]
    fake_child(crash=[bad])
    assert cli.main(["status", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "2 completed, 0 failed, 0 running, 0 missing, 1 corrupt ('run' computes them again)" in out
    assert re.search(rf"corrupt\s+{bad.stem}\s+mu=1.0\s+not a readable netCDF file .*SIGSEGV", out), out
    with pytest.raises(CorruptFileError, match=re.escape(str(bad))):
        with open_run(bad):
            pass
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = open_sweep(folder)
    assert [str(w.message).split(":")[0] for w in caught if w.category is CorruptRunWarning] == [str(bad)]
    assert list(ds["status"].values) == ["missing", "completed", "completed"]
    assert cli.main(["plot", str(folder), "--kind", "trajectories", "--out", str(tmp_path / "figures")]) in (0, 2)
    err = capsys.readouterr().err
    assert str(bad) in err and "Traceback" not in err

    assert cli.main(["run", str(path), "--out", str(folder), "--serial"]) == 0
    out = capsys.readouterr().out
    assert f"corrupt result {bad.name}" in out and "2 already there; 1 to run serially" in out
    new_process(monkeypatch)  # the new file is the index's: no child needed to trust it
    before = probe.spawned
    assert cli.main(["status", str(folder)]) == 0
    assert "3 completed, 0 failed, 0 running, 0 missing\n" in capsys.readouterr().out
    assert probe.spawned == before


def test_a_folder_without_its_index_costs_one_child_once(complete, tmp_path, monkeypatch, capsys):
    _, folder, _ = unindexed_copy(complete, tmp_path)
    new_process(monkeypatch)
    before = probe.spawned
    assert cli.main(["status", str(folder)]) == 0
    assert probe.spawned - before == 1  # three files, one child
    new_process(monkeypatch)
    for command in (["status", str(folder)], ["status", str(folder)]):
        assert cli.main(command) == 0
    open_sweep(folder).load()
    assert probe.spawned - before == 1  # indexed: no child again
    assert "3 completed" in capsys.readouterr().out


def test_with_the_probe_off_files_are_opened_here(complete, tmp_path, monkeypatch):
    monkeypatch.setattr(probe, "ENABLED", False)
    _, folder, files = unindexed_copy(complete, tmp_path)
    before = probe.spawned
    assert check_run(files[0])["status"] == "completed"
    assert probe.spawned == before
