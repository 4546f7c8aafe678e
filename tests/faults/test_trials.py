"""The fault trials of a results folder, as tests with their counts asserted (slow: about 2 minutes).

* kill -9 of ``angio-sweep run`` at seeded random moments, then the same command again: every final file
  bitwise equal (timings aside) to an uninterrupted sweep's, no completed run started again;
* three runners on one folder: every run computed once, the results those of one runner;
* systematic byte flips in ``sweep.json``, ``index.jsonl`` and a run file, each followed by ``run`` and
  ``status``: never a traceback, exit 0, 1 or 2 with a message naming the file, and never a silent wrong
  result (after ``run`` exits 0, every run reads back as the undamaged sweep's);
* forged locks of any content: a run completes after the claim timeout;
* crafted folders: a run id that leaves the folder, symbolic links out of it.

``open_sweep`` of a damaged folder is the undamaged sweep, an error naming the file, or the sweep without
the damaged run and a ``CorruptRunWarning`` naming it.
"""

from __future__ import annotations

import collections
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import xarray as xr

from angio_sweep.cli import main as cli
from angio_sweep.sweep import probe
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.folder_errors import CorruptRunWarning
from angio_sweep.sweep.integrity import ATTRS_DIGEST
from angio_sweep.sweep.locks import LOCK_SUFFIX, LOCKS_DIR
from angio_sweep.sweep.runfile import read_run
from angio_sweep.sweep.runlog import read_log
from angio_sweep.sweep.runner import SweepOptions, run_sweep

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
SEED = 27  # of the kill moments and nothing else
# eight runs of about 0.3 s each: a sweep that can be killed between its first result and its last
EIGHT = """
[experiment]
name = "trials"
scene = "tumour"
[grid]
shape = [32, 32]
[time]
t_end = 4.0
[output]
field_interval = 2.0
cell_interval = 1.0
[sweep]
replicates = 2
[[sweep.axes]]
name = "mu"
key = "params.mu"
values = [1.0, 10.0, 50.0, 100.0]
"""
# two runs of a few milliseconds: a flip costs a check and at most one run
TWO = """
[experiment]
name = "flips"
scene = "tumour"
[grid]
shape = [16, 16]
[time]
t_end = 0.02
[output]
field_interval = 0.01
cell_interval = 0.01
[sweep]
replicates = 2
"""
VOLATILE = {
    "wall_time",
    "cpu_time",
    "solver_time",
    "tracker_time",
    "compile_time",
    "setup_time",
    "compute_time",
    "compute_cpu_time",
    "started",
    "host",
    "sweep_folder",
    "git_commit",
    "git_dirty",
    "history",
    ATTRS_DIGEST,  # a digest of the attributes: it changes with the timings above
}


def stable(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` without what differs between executions of the same run (timings, host, folder, commit)."""
    ds = ds.drop_vars([v for v in ("wall_time", "elapsed", "elapsed_cpu") if v in ds.data_vars]).copy()
    ds.attrs = {k: v for k, v in ds.attrs.items() if k not in VOLATILE and not k.startswith("digest")}
    return ds


def results(folder: Path) -> dict[str, xr.Dataset]:
    return {p.name: stable(read_run(p)) for p in sorted(folder.glob("*.nc"))}


def starts(folder: Path) -> collections.Counter:
    return collections.Counter(e["run_id"] for e in read_log(folder) if e["event"] == "start")


def listing(folder: Path) -> dict[str, tuple[int, int]]:
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in folder.glob("*.nc")}


def cli_run(folder: Path, path: Path, *extra) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "angio_sweep.cli.main", "run", str(path), "--out", str(folder), "--quiet", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def eight(tmp_path_factory):
    """The experiment file and its uninterrupted results."""
    tmp = tmp_path_factory.mktemp("eight")
    path = tmp / "trials.toml"
    path.write_text(EIGHT)
    run_sweep(load_experiment(path), SweepOptions(out_dir=tmp / "reference", mode="serial", quiet=True))
    return path, results(tmp / "reference")


# --- kill -9 at seeded moments, then resume ------------------------------------------------------------


def test_kill_9_at_seeded_moments_then_resume_equals_an_uninterrupted_sweep(eight, tmp_path):
    path, reference = eight
    folder = tmp_path / "killed"
    rng = random.Random(SEED)
    kills = mid_sweep = 0
    for _ in range(3):  # each: wait for k more results, then a random fraction of a run, then kill -9
        before = listing(folder) if folder.exists() else {}
        if len(before) >= 7:
            break
        k, delay = rng.randint(1, 3), rng.uniform(0.0, 0.3)
        started = starts(folder) if folder.exists() else collections.Counter()
        proc = cli_run(folder, path, "--serial")
        deadline = time.monotonic() + 120
        while len(list(folder.glob("*.nc"))) < min(len(before) + k, 7) and proc.poll() is None:
            assert time.monotonic() < deadline, "no results appeared"
            time.sleep(0.01)
        time.sleep(delay)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            kills += 1
        proc.wait()
        after = listing(folder)
        mid_sweep += 0 < len(after) < 8
        assert {n: after[n] for n in before} == before  # finished runs neither recomputed nor rewritten
        assert not set(starts(folder) - started) & {n[:-3] for n in before}
    assert kills >= 2 and mid_sweep >= 2, (kills, mid_sweep)
    finished = listing(folder)
    started = starts(folder)
    done = subprocess.run(
        [sys.executable, "-m", "angio_sweep.cli.main", "run", str(path), "--out", str(folder), "--serial", "--quiet"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    after = listing(folder)
    assert {n: after[n] for n in finished} == finished
    resumed = starts(folder) - started
    assert not set(resumed) & {n[:-3] for n in finished}
    assert len(after) == 8 and set(starts(folder)) == {n[:-3] for n in after}
    got = results(folder)
    assert sorted(got) == sorted(reference)
    for name, ds in reference.items():
        xr.testing.assert_identical(got[name], ds)
    assert not [p for p in folder.rglob("*") if ".tmp" in p.name]  # no temporary left
    assert not list((folder / LOCKS_DIR).iterdir())


# --- several runners on one folder ---------------------------------------------------------------------


def test_three_runners_on_one_folder_compute_each_run_once(eight, tmp_path):
    path, reference = eight
    folder = tmp_path / "shared"
    procs = [cli_run(folder, path, "--serial")]
    time.sleep(0.5)
    procs += [cli_run(folder, path, "--serial") for _ in range(2)]
    outputs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], outputs
    counts = starts(folder)
    assert len(counts) == 8 and set(counts.values()) == {1}  # 0 runs computed twice
    got = results(folder)
    for name, ds in reference.items():
        xr.testing.assert_identical(got[name], ds)


# --- forged locks --------------------------------------------------------------------------------------

FORGED = [b"\x00\xff\xfe binary", b"[1, 2, 3]", b'"a string"', b"null", b'{"pid": 1180591620717411303424}', b""]


def test_forged_locks_of_any_content_are_taken_over_and_every_run_completes(tmp_path):
    """Six locks of junk and one from tomorrow, on 7 of 8 runs: ``run --claim-timeout 4`` computes them all."""
    path = tmp_path / "locks.toml"
    path.write_text(TWO.replace("replicates = 2", "replicates = 8"))
    reference = tmp_path / "reference"
    run_sweep(load_experiment(path), SweepOptions(out_dir=reference, mode="serial", quiet=True))
    folder = tmp_path / "forged"
    shutil.copytree(reference, folder)
    victims = sorted(folder.glob("*.nc"))[: len(FORGED) + 1]
    locks = folder / LOCKS_DIR
    locks.mkdir(exist_ok=True)
    for run_file, content in zip(victims, FORGED):
        run_file.unlink()
        (locks / f"{run_file.stem}{LOCK_SUFFIX}").write_bytes(content)
    future = victims[len(FORGED)]  # a lock that claims to be from tomorrow
    future.unlink()
    lock = locks / f"{future.stem}{LOCK_SUFFIX}"
    lock.write_text(json.dumps({"pid": 1, "host": "elsewhere", "token": "x"}))
    os.utime(lock, (time.time() + 86400, time.time() + 86400))
    t0 = time.monotonic()
    code = cli.main(["run", str(path), "--out", str(folder), "--serial", "--quiet", "--claim-timeout", "4"])
    assert code == 0
    assert time.monotonic() - t0 < 90
    got, expected = results(folder), results(reference)
    assert sorted(got) == sorted(expected)
    for name, ds in expected.items():
        xr.testing.assert_identical(got[name], ds)
    assert not list(locks.iterdir())


# --- systematic byte flips -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("two")
    path = tmp / "flips.toml"
    path.write_text(TWO)
    folder = tmp / "pristine"
    run_sweep(load_experiment(path), SweepOptions(out_dir=folder, mode="serial", quiet=True))
    from angio_sweep.api import open_sweep

    PRISTINE[:] = [stable(open_sweep(folder).load())]
    return path, folder, results(folder)


def _flip_trials(two, tmp_path, target, capsys, flips: int = 16) -> collections.Counter:
    """Flip one bit at ``flips`` evenly spaced bytes of ``target`` (a file of the folder), one flip at a time in
    a fresh copy; after each: ``run``, then ``status``. Counts of what became of the flips."""
    path, pristine, reference = two
    size = (pristine / target).stat().st_size
    outcome: collections.Counter = collections.Counter()
    bad: list[str] = []
    for position in sorted({round(i * (size - 1) / max(flips - 1, 1)) for i in range(flips)}):
        folder = tmp_path / f"flip{position}"
        shutil.copytree(pristine, folder)
        data = bytearray((folder / target).read_bytes())
        data[position] ^= 0x01
        (folder / target).write_bytes(bytes(data))
        try:
            status = cli.main(["status", str(folder)])
            status_err = capsys.readouterr().err
            opened = _opened(folder)
            code = cli.main(["run", str(path), "--out", str(folder), "--serial", "--quiet"])
            err = capsys.readouterr().err
        except BaseException as exc:  # noqa: BLE001 - the trial counts it
            outcome["traceback"] += 1
            bad.append(f"byte {position}: {type(exc).__name__}: {exc}")
            shutil.rmtree(folder)
            continue
        name = target.split("/")[-1]
        if opened not in ("same", "refused naming the file"):
            bad.append(f"byte {position}: open_sweep: {opened}")
        if code not in (0, 1, 2) or status not in (0, 1, 2):
            outcome["bad exit"] += 1
            bad.append(f"byte {position}: run {code}, status {status}")
        elif code == 2 or status == 2:
            named = all(name in e for e, c in ((err, code), (status_err, status)) if c == 2)
            outcome["refused, file named" if named else "refused, file NOT named"] += 1
            if not named:
                bad.append(f"byte {position}: {err or status_err}")
        else:
            try:
                got = results(folder)
                same = got.keys() == reference.keys() and all(got[n].identical(ds) for n, ds in reference.items())
            except Exception as exc:  # noqa: BLE001 - a run file left unreadable after 'run' exits 0
                same = False
                bad.append(f"byte {position}: unreadable after run: {exc}")
            outcome["harmless or repaired" if same else "SILENT WRONG RESULT"] += 1
            if not same:
                bad.append(f"byte {position}: run exited {code} with a different result")
        shutil.rmtree(folder)
    print(target, dict(outcome), *bad, sep="\n  ")
    assert not bad, bad
    return outcome


def _opened(folder: Path) -> str:
    """What ``open_sweep`` makes of a damaged folder, against the undamaged one's (``PRISTINE``)."""
    from angio_sweep.api import open_sweep

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ds = stable(open_sweep(folder).load())
    except Exception as exc:  # noqa: BLE001 - an error naming the damaged file is the right answer
        return "refused naming the file" if str(folder) in str(exc) else f"{type(exc).__name__}: {exc}"
    if ds.identical(PRISTINE[0]):
        return "same"
    named = [w for w in caught if issubclass(w.category, CorruptRunWarning) and str(folder) in str(w.message)]
    return "refused naming the file" if named else "A DIFFERENT SWEEP, WITHOUT A WORD"  # a run left out, named


PRISTINE: list[xr.Dataset] = []


def test_flips_in_sweep_json_are_detected_or_harmless(two, tmp_path, capsys):
    counts = _flip_trials(two, tmp_path, "sweep.json", capsys, flips=12)
    assert sum(counts.values()) == 12


def test_flips_in_the_index_are_detected_or_harmless(two, tmp_path, capsys):
    counts = _flip_trials(two, tmp_path, "index.jsonl", capsys, flips=8)
    assert sum(counts.values()) == 8


def test_flips_in_a_run_file_are_detected_or_harmless(two, tmp_path, capsys):
    """Each flipped file is new to the folder's index: it is opened first in a separate process (``probe``),
    so that a flip that crashes the netCDF library makes the file corrupt, not the command crash."""
    _, pristine, _ = two
    target = sorted(p.name for p in pristine.glob("*.nc"))[0]
    spawned = probe.spawned
    counts = _flip_trials(two, tmp_path, target, capsys, flips=12)
    assert sum(counts.values()) == 12
    assert counts["harmless or repaired"] + counts["refused, file named"] == 12
    assert probe.spawned - spawned >= 12  # every flipped version of the file was looked at in a child first


# --- crafted folders -----------------------------------------------------------------------------------


def test_a_run_id_that_leaves_the_folder_is_refused_naming_sweep_json(two, tmp_path, capsys):
    _, pristine, _ = two
    folder = tmp_path / "crafted"
    shutil.copytree(pristine, folder)
    outside = tmp_path / "elsewhere.nc"
    shutil.copy(next(pristine.glob("*.nc")), outside)
    manifest = json.loads((folder / "sweep.json").read_text())
    manifest["runs"][0]["run_id"] = "../elsewhere"
    (folder / "sweep.json").write_text(json.dumps(manifest))
    for command in (["status", str(folder)], ["plot", str(folder)]):
        assert cli.main(command) == 2, command
        err = capsys.readouterr().err
        assert "sweep.json" in err and "Traceback" not in err, err
    from angio_sweep.api import open_sweep

    with pytest.raises(Exception, match=r"sweep\.json"):
        open_sweep(folder)


@pytest.mark.parametrize("name", ["runlog.jsonl", "index.jsonl"])
def test_a_symlink_out_of_the_folder_is_never_written_through(two, tmp_path, capsys, name):
    path, pristine, _ = two
    folder = tmp_path / "linked"
    shutil.copytree(pristine, folder)
    outside = tmp_path / f"outside-{name}"
    outside.write_text("")
    (folder / name).unlink(missing_ok=True)
    (folder / name).symlink_to(outside)
    next(folder.glob("*.nc")).unlink()  # a run to do: the runner writes its log and index
    code = cli.main(["run", str(path), "--out", str(folder), "--serial", "--quiet"])
    capsys.readouterr()
    assert code in (0, 2)
    assert outside.read_text() == ""  # nothing written outside the folder
