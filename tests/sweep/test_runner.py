"""execute: serial and dask runs agree; resume skips what is done and survives kill -9; failures are
recorded and kept; claims keep concurrent runners from computing a run twice; provenance is complete."""

from __future__ import annotations

import collections
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from conftest import experiment_text

from angio_sweep.api import open_sweep
from angio_sweep.simulation import simulate
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.index import INDEX, RunIndex
from angio_sweep.sweep.locks import LOCKS_DIR, RunLocks, pid_alive
from angio_sweep.sweep.runfile import read_run, read_status
from angio_sweep.sweep.runlog import RunLog, read_log
from angio_sweep.sweep.runner import SweepOptions, run_sweep

ROOT = Path(__file__).resolve().parents[2]
PYTHON = sys.executable

SMALL = experiment_text(
    "small",
    t_end=0.04,
    field_interval=0.02,
    replicates=2,
    axes=(("mu", "params.mu", [1.0, 100.0]), ("M", "params.M", [0.0, 1.0])),
)

# runs of ~0.4 s each, so that a sweep can be killed between its first result and its last
SLOW = """
[experiment]
name = "slow"
scene = "tumour"
[grid]
shape = [32, 32]
[time]
t_end = 8.0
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

# an explicit Euler field step at dt = 0.002 on 256 x 256 is far past its stability limit (numpy
# backend: no compilation); the semi-implicit stepper takes the same dt
BLOWUP = """
[experiment]
name = "blowup"
scene = "tumour"
[grid]
shape = [256, 256]
[time]
t_end = 0.02
[output]
field_interval = 0.01
cell_interval = 0.01
[[sweep.axes]]
name = "stepper"
key = "stepper"
values = [{name = "auto"}, {name = "pypde", solver = "euler", backend = "numpy", allow_unstable = true}]
labels = ["semi-implicit", "euler"]
"""

# attributes that say when, where, how fast and from which commit, not what: they differ between executions
VOLATILE = (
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
    "angio_sweep_attrs_digest",  # the digest of all the attributes: of the ones above too
)  # others commit to the repository while a test runs


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def quiet(**kw) -> SweepOptions:
    return SweepOptions(quiet=True, **kw)


def stable(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` without what legitimately differs between executions (timings, host, folder)."""
    ds = ds.drop_vars([v for v in ("wall_time", "elapsed", "elapsed_cpu") if v in ds.data_vars]).copy()
    ds.attrs = {k: v for k, v in ds.attrs.items() if k not in VOLATILE}
    return ds


def starts(folder) -> collections.Counter:
    return collections.Counter(e["run_id"] for e in read_log(folder) if e["event"] == "start")


def listing(folder: Path) -> dict[str, tuple[int, int]]:
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in folder.glob("*.nc")}


# --- serial vs dask -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def cluster():
    """A real scheduler and two worker processes on loopback, started for these tests."""
    from distributed import LocalCluster

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
        local = LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        )
    with local:
        yield local


def test_serial_and_dask_cluster_give_identical_datasets(tmp_path, cluster):
    path = write(tmp_path, SMALL)
    experiment = load_experiment(path)
    serial = run_sweep(experiment, quiet(out_dir=tmp_path / "serial", mode="serial"))
    dask = run_sweep(
        experiment, quiet(out_dir=tmp_path / "dask", mode="scheduler", scheduler=cluster.scheduler_address)
    )
    assert [o.status for o in serial.outcomes] == ["completed"] * 8
    assert sorted(o.run_id for o in dask.outcomes) == sorted(o.run_id for o in serial.outcomes)
    hosts = {read_run(o.path).attrs["host"] for o in dask.outcomes}
    assert hosts  # computed in the workers, written here
    for outcome in serial.outcomes:
        xr.testing.assert_identical(
            stable(read_run(outcome.path)), stable(read_run(tmp_path / "dask" / outcome.path.name))
        )
    xr.testing.assert_identical(
        stable(open_sweep(tmp_path / "serial").load()), stable(open_sweep(tmp_path / "dask").load())
    )


def test_local_dask_processes(tmp_path):
    """The default mode: a LocalCluster of worker processes started (and stopped) by the runner."""
    path = write(tmp_path, SMALL)
    result = run_sweep(load_experiment(path), quiet(out_dir=tmp_path / "out", mode="local", workers=2))
    assert [o.status for o in result.outcomes] == ["completed"] * 8
    pids = {e["pid"] for e in read_log(tmp_path / "out")}
    assert pids == {os.getpid()}  # only the runner writes files and log lines
    assert not list((tmp_path / "out" / LOCKS_DIR).iterdir())


# --- resume --------------------------------------------------------------------------------


def test_second_run_computes_nothing(tmp_path, monkeypatch):
    path = write(tmp_path, SMALL)
    run_sweep(load_experiment(path), quiet(out_dir=tmp_path, mode="serial"))
    before = listing(tmp_path)
    monkeypatch.setattr(simulate, "run", lambda *a, **k: pytest.fail("recomputed a finished run"))
    result = run_sweep(load_experiment(path), quiet(out_dir=tmp_path, mode="serial"))
    assert all(o.skipped for o in result.outcomes) and len(result.outcomes) == 8
    assert listing(tmp_path) == before
    assert set(starts(tmp_path).values()) == {1}


def test_a_changed_configuration_gets_new_files_and_never_mixes(tmp_path):
    path = write(tmp_path, SMALL)
    first = run_sweep(load_experiment(path), quiet(out_dir=tmp_path, mode="serial"))
    old = {o.run_id for o in first.outcomes}
    path.write_text(SMALL.replace("values = [1.0, 100.0]", "values = [1.0, 30.0]"))
    second = run_sweep(load_experiment(path), quiet(out_dir=tmp_path, mode="serial"))
    new = {o.run_id for o in second.outcomes}
    kept = {o.run_id for o in second.outcomes if o.skipped}
    assert len(kept) == 4 and kept < old  # the mu = 1 runs did not change
    assert len(new - old) == 4
    ds = open_sweep(tmp_path)
    assert list(ds.mu.values) == [1.0, 30.0]
    assert set(np.ravel(ds.run_id.values)) == new  # the manifest lists this configuration's runs only
    assert any(e["event"] == "manifest-replaced" for e in read_log(tmp_path))
    assert len(list(tmp_path.glob("*.nc"))) == 12  # the old results are still there, untouched


def _run_cli(folder: Path, path: Path, *extra) -> subprocess.Popen:
    return subprocess.Popen(
        [PYTHON, "-m", "angio_sweep.cli.main", "run", str(path), "--out", str(folder), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        cwd=ROOT,
    )


def _wait_for_results(folder: Path, n: int, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while len(list(folder.glob("*.nc"))) < n:
        assert proc.poll() is None, f"the sweep ended before it could be killed: {proc.communicate()}"
        assert time.monotonic() < deadline, "no results appeared"
        time.sleep(0.02)


def _kill_and_resume(tmp_path: Path, *extra) -> None:
    path = write(tmp_path, SLOW)
    folder = tmp_path / "killed"
    proc = _run_cli(folder, path, *extra)
    _wait_for_results(folder, 2, proc)
    os.killpg(proc.pid, signal.SIGKILL)  # the runner and any worker it started
    proc.wait()
    finished = listing(folder)
    assert 2 <= len(finished) < 8, "killed too late to test anything"
    started_before = starts(folder)
    assert any(pid_alive(e["pid"]) is False for e in read_log(folder))

    result = run_sweep(load_experiment(path), quiet(out_dir=folder, mode="serial"))
    assert [o.status for o in result.outcomes] == ["completed"] * 8
    after = listing(folder)
    assert {k: after[k] for k in finished} == finished  # finished runs were neither recomputed nor rewritten
    resumed = starts(folder) - started_before
    assert not set(resumed) & {name[:-3] for name in finished}
    assert set(starts(folder)) == {name[:-3] for name in after} and len(after) == 8
    assert not [p for p in folder.iterdir() if p.name.startswith(".") and p.name != LOCKS_DIR]  # no temporaries
    assert not list((folder / LOCKS_DIR).iterdir())
    index = RunIndex(folder)  # every result indexed, the killed runner's included, and as its file says
    for name in after:
        entry = index.entry(name[:-3])
        assert entry is not None and entry["status"]["status"] == read_status(folder / name)["status"]

    reference = run_sweep(load_experiment(path), quiet(out_dir=tmp_path / "reference", mode="serial"))
    assert sorted(p.name for p in (tmp_path / "reference").glob("*.nc")) == sorted(after)
    for outcome in reference.outcomes:
        xr.testing.assert_identical(stable(read_run(outcome.path)), stable(read_run(folder / outcome.path.name)))
    xr.testing.assert_identical(stable(open_sweep(folder).load()), stable(open_sweep(tmp_path / "reference").load()))


def test_kill_9_mid_sweep_then_resume_equals_an_uninterrupted_sweep(tmp_path):
    _kill_and_resume(tmp_path, "--serial")


@pytest.mark.slow
def test_kill_9_of_runner_and_dask_workers_then_resume(tmp_path):
    _kill_and_resume(tmp_path, "--workers", "2")


# --- failures -------------------------------------------------------------------------------


def test_a_blow_up_is_recorded_as_failed_the_rest_completes_and_the_sweep_opens(tmp_path):
    path = write(tmp_path, BLOWUP)
    result = run_sweep(load_experiment(path), quiet(out_dir=tmp_path, mode="serial"))
    by_label = {o.label: o for o in result.outcomes}
    assert by_label["stepper=semi-implicit"].status == "completed"
    failed = by_label["stepper=euler"]
    assert failed.status == "failed" and "outside" in failed.failure_reason
    attrs = read_run(failed.path).attrs
    assert attrs["status"] == "failed" and 0 < attrs["failure_step"] < 10
    assert any(
        e["event"] == "fail" and e["run_id"] == failed.run_id and e["failure_step"] == attrs["failure_step"]
        for e in read_log(tmp_path)
    )

    ds = open_sweep(tmp_path)
    assert list(ds.status.values) == ["completed", "failed"]
    assert ds.failure_step.sel(stepper="euler") == attrs["failure_step"]
    assert "outside" in str(ds.failure_reason.sel(stepper="euler").values)
    assert bool(ds.f.sel(stepper="euler").isnull().all())  # no partial data mixed in
    assert bool(ds.f.sel(stepper="semi-implicit").notnull().all())
    assert ds.step.sel(stepper="euler").values.tolist() == [-1] * ds.sizes["time"]

    again = run_sweep(load_experiment(path), quiet(out_dir=tmp_path, mode="serial"))
    assert all(o.skipped for o in again.outcomes)  # kept: a failure is a result
    retried = run_sweep(load_experiment(path), quiet(out_dir=tmp_path, mode="serial", retry_failed=True))
    assert [o.skipped for o in retried.outcomes] == [True, False]
    assert starts(tmp_path)[failed.run_id] == 2


def test_missing_runs_open_as_missing(tmp_path):
    path = write(tmp_path, SMALL)
    run_sweep(load_experiment(path), quiet(out_dir=tmp_path, mode="serial"))
    (victim,) = [
        p
        for p in tmp_path.glob("*.nc")
        if read_run(p).attrs["sweep_seed"] == 1
        and read_run(p).attrs["sweep_mu"] == 100.0
        and read_run(p).attrs["sweep_M"] == 0.0
    ]
    victim.unlink()
    ds = open_sweep(tmp_path)
    assert str(ds.status.sel(mu=100.0, M=0.0, seed=1).values) == "missing"
    assert int((ds.status == "completed").sum()) == 7
    assert bool(ds.position.sel(mu=100.0, M=0.0, seed=1).isnull().all())


# --- claims and concurrent runners ------------------------------------------------------------


def test_claims_exclude_each_other_and_release(tmp_path):
    a, b = RunLocks(tmp_path), RunLocks(tmp_path)
    assert a.try_lock("r1") == (True, None)
    assert b.try_lock("r1") == (False, None)
    assert b.is_locked("r1")["token"] == a.token
    b.release("r1")  # not b's: nothing happens
    assert (tmp_path / LOCKS_DIR / "r1.lock").exists()
    a.release("r1")
    assert b.try_lock("r1") == (True, None)


def test_a_dead_holder_on_this_host_is_stale(tmp_path):
    dead = subprocess.Popen([PYTHON, "-c", "pass"])
    dead.wait()
    a = RunLocks(tmp_path)
    a.try_lock("r1")
    record = json.loads(a.path("r1").read_text())
    a.path("r1").write_text(json.dumps({**record, "pid": dead.pid, "token": "dead"}))
    b = RunLocks(tmp_path)
    claimed, reason = b.try_lock("r1")
    assert claimed and f"pid {dead.pid}" in reason


def test_an_old_claim_from_another_host_is_stale_a_fresh_one_is_not(tmp_path):
    a = RunLocks(tmp_path, stale_after=60)
    a.path("r1").parent.mkdir(exist_ok=True)
    a.path("r1").write_text(json.dumps({"host": "elsewhere", "pid": 1, "token": "x"}))
    assert a.try_lock("r1") == (False, None)  # fresh: its holder may be at work
    old = time.time() - 120
    os.utime(a.path("r1"), (old, old))
    claimed, reason = a.try_lock("r1")
    assert claimed and "no heartbeat" in reason


def test_a_live_runner_keeps_its_claims_fresh(tmp_path):
    from angio_sweep.sweep.locks import Heartbeat

    a = RunLocks(tmp_path, stale_after=2)
    a.try_lock("r1")
    old = time.time() - 100
    os.utime(a.path("r1"), (old, old))
    with Heartbeat(a, every=0.05):
        time.sleep(0.3)
    assert time.time() - a.path("r1").stat().st_mtime < 2
    assert RunLocks(tmp_path, stale_after=2).try_lock("r1") == (False, None)


def test_run_log_survives_a_cut_last_line(tmp_path):
    log = RunLog(tmp_path, "me")
    log.append("start", run_id="a")
    log.append("finish", run_id="a")
    with open(tmp_path / "runlog.jsonl", "a") as fh:
        fh.write('{"event": "sta')  # a writer killed mid-line
    assert [e["event"] for e in read_log(tmp_path)] == ["start", "finish"]


def test_two_runners_on_one_folder_compute_each_run_once(tmp_path):
    path = write(tmp_path, SLOW.replace("replicates = 2", "replicates = 4"))  # 16 runs: long enough to overlap
    folder = tmp_path / "shared"
    procs = [_run_cli(folder, path, "--serial") for _ in range(2)]
    outputs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outputs
    counts = starts(folder)
    assert len(counts) == 16 and set(counts.values()) == {1}
    runners = {e["runner"] for e in read_log(folder) if e["event"] == "start"}
    assert len(runners) == 2  # both did some of the work
    index = RunIndex(folder)  # both appended to one index: an entry per file, none lost or cut
    assert {json.loads(line)["run_id"] for line in (folder / INDEX).read_text().splitlines()} == set(counts)
    for nc in folder.glob("*.nc"):
        assert read_status(nc)["status"] == "completed"
        assert index.entry(nc.stem)["status"]["wall_time"] == read_status(nc)["wall_time"]
        read_run(nc)
    ds = open_sweep(folder)
    assert bool((ds.status == "completed").all())


# --- provenance ---------------------------------------------------------------------------------


def test_every_file_says_where_it_came_from(tmp_path):
    path = write(tmp_path, SMALL)
    result = run_sweep(load_experiment(path), quiet(out_dir=tmp_path, mode="serial"))
    outcome = result.outcomes[5]
    attrs = read_run(outcome.path).attrs
    for key in (
        "angio_sweep_version",
        "py_pde_version",
        "numpy_version",
        "xarray_version",
        "numba_version",
        "host",
        "started",
        "wall_time",
        "steps_taken",
        "config_json",
    ):
        assert key in attrs, key
    assert attrs["experiment_file_text"] == SMALL and attrs["experiment_file_path"] == str(path.resolve())
    assert attrs["run_id"] == outcome.run_id == outcome.path.stem
    assert attrs["sweep_dims"] == "mu M seed"
    assert (attrs["sweep_mu"], attrs["sweep_M"], attrs["sweep_seed"]) == (100.0, 0.0, 1)
    assert attrs["param_mu"] == 100.0 and attrs["seed"] == 1
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
    if commit.returncode == 0:
        assert attrs["git_commit"] == commit.stdout.strip() and attrs["git_dirty"] in (0, 1)


def test_an_empty_claim_is_stale_after_a_minute(tmp_path):
    a = RunLocks(tmp_path)
    a.path("r1").write_text("")  # created with O_EXCL, then the writer was killed
    assert a.try_lock("r1") == (False, None)
    old = time.time() - 61
    os.utime(a.path("r1"), (old, old))
    claimed, reason = a.try_lock("r1")
    assert claimed and "unreadable lock" in reason


def test_a_dead_runners_claim_on_a_finished_run_is_cleared(tmp_path):
    """Killed after renaming its result into place, before releasing the claim."""
    path = write(tmp_path, SMALL)
    result = run_sweep(load_experiment(path), quiet(out_dir=tmp_path, mode="serial"))
    rid = result.outcomes[3].run_id
    dead = subprocess.Popen([PYTHON, "-c", "pass"])
    dead.wait()
    claim = tmp_path / LOCKS_DIR / f"{rid}.lock"
    claim.write_text(json.dumps({"host": os.uname().nodename, "pid": dead.pid, "token": "dead"}))
    again = run_sweep(load_experiment(path), quiet(out_dir=tmp_path, mode="serial"))
    assert all(o.skipped for o in again.outcomes) and not claim.exists()
    assert [e["run_id"] for e in read_log(tmp_path) if e["event"] == "lock-cleared"] == [rid]


def test_local_workers_keep_glibcs_dynamic_malloc_thresholds():
    """dask's default MALLOC_TRIM_THRESHOLD_ makes every run ~35% slower (see execute.WORKER_ENVIRON)."""
    from angio_sweep.sweep.backends import DaskBackend

    backend = DaskBackend(lambda *a: None, workers=1)
    try:
        environ = backend.client.run(
            lambda: {k: os.environ.get(k) for k in ("MALLOC_TRIM_THRESHOLD_", "OMP_NUM_THREADS")}
        )
    finally:
        backend.close()
    assert list(environ.values()) == [{"MALLOC_TRIM_THRESHOLD_": None, "OMP_NUM_THREADS": "1"}]


def test_local_workers_share_numba_threads_out():
    """Each local worker runs numba (the threaded CG of 1000 x 1000 grids) on cores // workers threads."""
    from angio_sweep.sweep.backends import DaskBackend
    from angio_sweep.sweep.compute import share_numba_threads

    backend = DaskBackend(lambda *a: None, workers=2)
    try:
        assert backend.numba_threads == max(1, (os.cpu_count() or 1) // 2)
        got = backend.client.submit(share_numba_threads, backend.numba_threads, pure=False).result()
    finally:
        backend.close()
    assert got == min(backend.numba_threads, __import__("numba").config.NUMBA_NUM_THREADS)


# a stability study of 8 points of ~0.4 s each: a study is a sweep, killed and resumed like one
SLOW_STUDY = """
[experiment]
name = "slow-study"
scene = "tumour"
[params]
noise = 0.0
[study]
kind = "stability"
steps = 2000
[study.map]
dt = [0.004, 0.002]
grid = [32, 40]
[[study.method]]
label = "semi-implicit"
stepper = { name = "semi-implicit" }
[[study.method]]
label = "semi-implicit, implicit everywhere"
stepper = { name = "semi-implicit", explicit_safety = 0.0 }
"""


def test_kill_9_mid_study_then_resume_recomputes_nothing(tmp_path):
    path = write(tmp_path, SLOW_STUDY)
    folder = tmp_path / "killed"
    proc = _run_cli(folder, path, "--serial")
    _wait_for_results(folder, 2, proc)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = listing(folder)
    assert 2 <= len(finished) < 8, "killed too late to test anything"
    started_before = starts(folder)
    done = subprocess.run(
        [PYTHON, "-m", "angio_sweep.cli.main", "run", str(path), "--out", str(folder), "--serial", "--quiet"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    after = listing(folder)
    assert len(after) == 8 and {k: after[k] for k in finished} == finished  # nothing finished was redone
    assert not set(starts(folder) - started_before) & {name[:-3] for name in finished}
    assert (folder / "analysis" / "stability.nc").is_file() and (folder / "figures" / "stability_map.png").is_file()
    ds = open_sweep(folder)
    assert ds.sizes["point"] == 8 and set(ds["status"].values) == {"completed"}
    assert sorted(set(ds["method"].values)) == ["semi-implicit", "semi-implicit, implicit everywhere"]


def test_run_configs_goes_through_the_runner_and_gives_the_numbers_of_a_direct_run(tmp_path):
    """``api.run_configs``: the runs of configurations built in Python get the folder of a sweep (files,
    index, log), are read back on a second call instead of computed, and hold a direct run's numbers."""
    from angio_sweep.api import resolve_scene, run_configs
    from angio_sweep.simulation.simulate import run
    from angio_sweep.sweep.index import INDEX
    from angio_sweep.sweep.runlog import read_log

    tiny = {"grid": {"shape": [16, 16]}, "time": {"t_end": 0.02}, "output": {"field_interval": 0.01}}
    configs = [resolve_scene("tumour", params={"mu": mu}, **tiny) for mu in (1.0, 10.0)]
    first = run_configs(configs, tmp_path / "out", name="pair")
    assert [ds.attrs["status"] for ds in first] == ["completed", "completed"]
    assert (tmp_path / "out" / INDEX).is_file() and len(list((tmp_path / "out").glob("*.nc"))) == 2
    direct = run(configs[1])
    for name in ("f", "position", "polarity"):
        np.testing.assert_array_equal(first[1][name].values, direct[name].values)
    second = run_configs(configs, tmp_path / "out", name="pair")
    assert [e["event"] for e in read_log(tmp_path / "out")].count("finish") == 2  # nothing computed again
    np.testing.assert_array_equal(second[0]["f"].values, first[0]["f"].values)
