"""Integrity of a results folder: checksummed run files, corrupt and truncated files found and recomputed,
the run log reconciled, a full disk and an unreachable scheduler stop cleanly, a complete folder may be read-only."""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import experiment_text, flip_byte_in, tmpfs

from angio_sweep.cli import main as cli
from angio_sweep.sweep import runner as runner_module
from angio_sweep.sweep.atomic import ResultsWriteError
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.folder import MANIFEST, read_manifest
from angio_sweep.sweep.runfile import check_run, run_path
from angio_sweep.sweep.runlog import HOST, RUN_LOG, read_log
from angio_sweep.sweep.runner import SweepOptions, run_sweep

TINY = experiment_text(
    t_end=0.04, field_interval=0.02, cell_interval=0.02, axes=(("mu", "params.mu", [1.0, 10.0, 100.0]),)
)


def experiment_file(tmp_path: Path, text: str = TINY) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def run_cli(*argv) -> int:
    return cli.main(["run", *map(str, argv), "--serial"])


def tree(folder: Path) -> dict[str, tuple]:
    """Every file and directory of a folder with its inode, size and mtime: what changes on any write."""
    out = {}
    for p in sorted(folder.rglob("*")):
        st = p.stat()
        out[str(p.relative_to(folder))] = (st.st_ino, st.st_size, st.st_mtime_ns)
    return out


def rids(folder: Path) -> list[str]:
    return [r["run_id"] for r in read_manifest(folder)["runs"]]


@pytest.fixture(scope="module")
def complete(tmp_path_factory):
    """A complete 3-run sweep folder, computed once; tests copy it."""
    base = tmp_path_factory.mktemp("complete")
    path = experiment_file(base)
    run_sweep(load_experiment(path), SweepOptions(out_dir=base / "out", mode="serial", quiet=True))
    return path, base / "out"


def copy_of(complete, tmp_path: Path) -> tuple[Path, Path]:
    """(the experiment file, a copy of its complete folder): the same file, so that the manifest is unchanged."""
    path, folder = complete
    shutil.copytree(folder, tmp_path / "out")
    return path, tmp_path / "out"


# --- checksums -------------------------------------------------------------------------------


def test_every_array_variable_is_checksummed(complete):
    _, folder = complete
    with h5py.File(run_path(folder, rids(folder)[0]), "r") as h5:
        arrays = {
            name: ds
            for name, ds in h5.items()
            if isinstance(ds, h5py.Dataset)
            and ds.ndim
            and ds.size
            and not str(ds.attrs.get("NAME", b"")).startswith("b'This is a netCDF dimension but not")
        }
        assert {"f", "step", "position", "time", "x", "y"} <= set(arrays)
        assert {name for name, ds in arrays.items() if not ds.fletcher32} == set()


@pytest.mark.parametrize("variable", ["f", "step", "position"])
def test_a_flipped_data_byte_is_corrupt_not_completed(complete, tmp_path, variable):
    _, folder = complete
    path = tmp_path / "run.nc"
    shutil.copy(run_path(folder, rids(folder)[0]), path)
    assert check_run(path)["status"] == "completed"
    flip_byte_in(path, variable)
    state = check_run(path)
    assert state["status"] == "corrupt" and f"variable '{variable}'" in state["corrupt_reason"]


def test_status_says_corrupt_and_run_recomputes_only_that_file(complete, tmp_path, capsys):
    path, folder = copy_of(complete, tmp_path)
    bad, truncated, good = (run_path(folder, rid) for rid in rids(folder))
    flip_byte_in(bad, "f")
    with open(truncated, "r+b") as fh:
        fh.truncate(truncated.stat().st_size // 2)
    good_before = (good.stat().st_ino, good.stat().st_mtime_ns)

    assert cli.main(["status", str(folder)]) == 0
    status = capsys.readouterr().out
    assert "1 completed, 0 failed, 0 running, 0 missing, 2 corrupt ('run' computes them again)" in status
    assert re.search(rf"corrupt\s+{bad.stem}\s+mu=1.0\s+variable 'f' does not read back", status)
    assert re.search(rf"corrupt\s+{truncated.stem}\s+mu=10.0\s+not a readable netCDF file", status)

    assert run_cli(path, "--out", folder) == 0
    out = capsys.readouterr().out
    assert f"corrupt result {bad.name}" in out and f"corrupt result {truncated.name}" in out
    assert "1 already there; 2 to run serially" in out
    assert check_run(bad)["status"] == check_run(truncated)["status"] == "completed"
    assert (good.stat().st_ino, good.stat().st_mtime_ns) == good_before  # the sound result is not touched
    events = read_log(folder)
    assert {e["run_id"] for e in events if e["event"] == "corrupt"} == {bad.stem, truncated.stem}
    assert [e["run_id"] for e in events[-5:] if e["event"] == "start"] == [bad.stem, truncated.stem]
    assert not list(folder.glob(".*.tmp-*"))
    assert cli.main(["status", str(folder)]) == 0
    assert "3 completed, 0 failed, 0 running, 0 missing\n" in capsys.readouterr().out


def test_run_verify_recomputes_a_file_damaged_behind_its_index_entry(complete, tmp_path, capsys):
    """Bit rot that keeps the size and the mtime: the index still describes the file. ``run`` believes it (the
    files are not opened: the cost of a resume stays that of reading the index); ``run --verify`` reads every
    file back whole first, as ``status --verify`` does, and computes the damaged one again."""
    path, folder = copy_of(complete, tmp_path)
    bad, *good = (run_path(folder, rid) for rid in rids(folder))
    st = bad.stat()
    flip_byte_in(bad, "f")
    os.utime(bad, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert bad.stat().st_size == st.st_size
    kept = {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in good}

    assert run_cli(path, "--out", folder) == 0
    assert "nothing to run" in capsys.readouterr().out
    assert check_run(bad)["status"] == "corrupt"  # the limit of a resume without --verify

    assert run_cli(path, "--out", folder, "--verify") == 0
    out = capsys.readouterr().out
    assert f"corrupt result {bad.name} (variable 'f' does not read back" in out
    assert "2 already there; 1 to run serially" in out
    assert check_run(bad)["status"] == "completed"
    assert {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in good} == kept  # sound results untouched
    assert [e["run_id"] for e in read_log(folder) if e["event"] == "corrupt"] == [bad.stem]
    assert run_cli(path, "--out", folder, "--verify") == 0
    assert "nothing to run" in capsys.readouterr().out


def test_a_killed_writers_temporary_is_removed_when_its_run_is_computed(complete, tmp_path):
    """Temporaries are found by one listing of the folder at triage (not one per run), and also when a run's
    lock is taken over from a writer killed after this sweep's triage."""
    path, folder = copy_of(complete, tmp_path)
    first, second, kept = rids(folder)
    for rid in (first, second):
        run_path(folder, rid).unlink()
    before = folder / f".{first}.nc.tmp-999999-0badf00d"
    before.write_bytes(b"\x89HDF\r\n a killed writer's")
    beside_kept = folder / f".{kept}.nc.tmp-999999-0badf00d"  # a finished run's: not locked, so not touched
    beside_kept.write_bytes(b"partial")
    later = folder / f".{second}.nc.tmp-999998-0badf00d"
    real_triage = runner_module._Runner.triage

    dead = subprocess.Popen(["true"])
    dead.wait()

    def triage_then_a_writer_dies(self):
        todo = real_triage(self)
        later.write_bytes(b"partial")  # a writer killed after triage, holding the run's lock (stale: pid gone)
        self.locks.path(second).write_text(
            json.dumps({"host": HOST, "pid": dead.pid, "token": "x", "runner": f"{HOST}:{dead.pid}:x", "time": "then"})
        )
        return todo

    runner_module._Runner.triage = triage_then_a_writer_dies
    try:
        result = run_sweep(load_experiment(path), SweepOptions(out_dir=folder, mode="serial", quiet=True))
    finally:
        runner_module._Runner.triage = real_triage
    assert any(e["event"] == "lock-taken-over" and e["run_id"] == second for e in read_log(folder))
    assert sorted(o.status for o in result.outcomes) == ["completed"] * 3
    assert not before.exists() and not later.exists() and beside_kept.exists()


# --- the run log -----------------------------------------------------------------------------


def test_a_result_without_its_finish_line_is_reconciled_once(complete, tmp_path):
    """A runner killed between renaming its result into place and logging it."""
    path, folder = copy_of(complete, tmp_path)
    lost = rids(folder)[1]
    log = folder / RUN_LOG
    log.write_text(
        "".join(
            line + "\n"
            for line in log.read_text().splitlines()
            if not (json.loads(line)["event"] == "finish" and json.loads(line)["run_id"] == lost)
        )
    )
    result = run_sweep(load_experiment(path), SweepOptions(out_dir=folder, mode="serial", quiet=True))
    assert all(o.skipped for o in result.outcomes)
    reconciled = [e for e in read_log(folder) if e["event"] == "reconciled"]
    assert [e["run_id"] for e in reconciled] == [lost]
    assert reconciled[0]["status"] == "completed" and reconciled[0]["coords"] == {"mu": 10.0}
    run_sweep(load_experiment(path), SweepOptions(out_dir=folder, mode="serial", quiet=True))
    assert len([e for e in read_log(folder) if e["event"] == "reconciled"]) == 1  # not again


# --- a complete folder is not written to -------------------------------------------------------


def test_run_on_a_complete_folder_writes_nothing(complete, tmp_path, capsys):
    path, folder = copy_of(complete, tmp_path)
    shutil.rmtree(folder / ".locks")
    before = tree(folder)
    assert run_cli(path, "--out", folder) == 0
    assert "3 already there; nothing to run" in capsys.readouterr().out
    assert tree(folder) == before  # sweep.json unchanged, no log line, no .locks/


def test_a_changed_manifest_is_still_written(complete, tmp_path):
    path, folder = copy_of(complete, tmp_path)
    manifest = json.loads((folder / MANIFEST).read_text())
    (folder / MANIFEST).write_text(json.dumps({**manifest, "experiment_text": "edited"}))
    run_sweep(load_experiment(path), SweepOptions(out_dir=folder, mode="serial", quiet=True))
    assert read_manifest(folder)["experiment_text"] == path.read_text()


def test_run_on_a_complete_read_only_folder_succeeds(complete, tmp_path, capsys):
    path = complete[0]
    with tmpfs("4m") as mount:
        shutil.copytree(complete[1], mount / "out")
        shutil.rmtree(mount / "out" / ".locks")
        subprocess.run(["mount", "-o", "remount,ro", str(mount)], check=True)
        with pytest.raises(OSError):
            (mount / "out" / "probe").write_text("")  # really read-only, even for root
        assert run_cli(path, "--out", mount / "out") == 0
        assert "nothing to run" in capsys.readouterr().out
        assert cli.main(["status", str(mount / "out")]) == 0
        assert "3 completed" in capsys.readouterr().out


# --- a full disk -----------------------------------------------------------------------------


def test_a_full_disk_stops_the_sweep_cleanly(complete, tmp_path, capsys):
    path = complete[0]
    first, *others = rids(complete[1])
    with tmpfs("1m") as mount:
        folder = mount / "out"
        shutil.copytree(complete[1], folder)
        for rid in others:
            run_path(folder, rid).unlink()
        kept = run_path(folder, first).read_bytes()
        free = os.statvfs(mount).f_bavail * os.statvfs(mount).f_frsize
        (mount / "filler").write_bytes(b"\0" * (free - 8 * 4096))  # room for log lines, not for a run file
        assert len(kept) > 8 * 4096
        code = run_cli(path, "--out", folder)
        err = capsys.readouterr().err
        assert code == 2
        assert err.startswith(
            f"error: cannot write {others[0]}.nc in the results folder {folder}/: "
            "No space left on device; the sweep stopped"
        )
        assert "Traceback" not in err
        assert run_path(folder, first).read_bytes() == kept  # the earlier result is intact
        assert not any(run_path(folder, rid).exists() for rid in others)
        assert [p.name for p in folder.iterdir() if p.name.startswith(".") and p.is_file()] == []  # no temporaries
        assert not list((folder / ".locks").iterdir())  # the lock is released
        assert read_log(folder)[-1]["event"] == "sweep-interrupted"


@pytest.mark.parametrize("mode", ["serial", "local"])
def test_a_write_error_is_the_same_clean_error_in_serial_and_dask_modes(complete, tmp_path, monkeypatch, mode):
    path, folder = copy_of(complete, tmp_path)
    first, *others = rids(folder)
    for rid in others:
        run_path(folder, rid).unlink()
    writes = []

    def full(ds, target):
        writes.append(target)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(target))

    monkeypatch.setattr(runner_module, "write_run", full)
    with pytest.raises(ResultsWriteError) as info:
        run_sweep(load_experiment(path), SweepOptions(out_dir=folder, mode=mode, workers=1, quiet=True))
    assert str(info.value) == (
        f"cannot write {writes[0].name} in the results folder {folder}/: No space left on "
        "device; the sweep stopped (the results written before are intact, no partial file "
        "is left)"
    )
    assert len(writes) == 1  # stopped at the first failed write
    assert check_run(run_path(folder, first))["status"] == "completed"
    assert read_log(folder)[-1]["event"] == "sweep-interrupted"


# --- an unreachable scheduler ----------------------------------------------------------------


@pytest.mark.slow  # dask tries to connect for its connect timeout, twice
def test_an_unreachable_scheduler_creates_nothing(complete, tmp_path, capsys):
    path, folder = copy_of(complete, tmp_path)
    run_path(folder, rids(folder)[0]).unlink()
    before = tree(folder)
    fresh = tmp_path / "fresh"
    for out in (fresh, folder):
        code = cli.main(["run", str(path), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9", "--quiet"])
        assert code == 2
        assert "cannot reach the dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err
    assert not fresh.exists()
    assert tree(folder) == before  # no manifest rewritten, no log line, no lock


def test_open_sweep_data_is_checksummed_too(complete, tmp_path):
    """A corrupt file that open_sweep still lists (status reads attributes only) fails loudly when read,
    with an error naming the file (not HDF5's bare ``RuntimeError: NetCDF: HDF error``)."""
    from angio_sweep.api import open_sweep
    from angio_sweep.sweep.integrity import CorruptFileError

    _, folder = copy_of(complete, tmp_path)
    bad = run_path(folder, rids(folder)[0])
    flip_byte_in(bad, "step")
    ds = open_sweep(folder)
    with pytest.raises(CorruptFileError, match=re.escape(f"{bad}: variable 'step' does not read back")):
        np.asarray(ds.step.values)
