"""Running from the command line: --set overrides, --dry-run, rerun of a result file, the choice of serial or
dask, the dask dashboard and a lost worker."""

from __future__ import annotations

import json
import os
import re
import signal
import time
import urllib.request
from pathlib import Path

import pytest
import xarray as xr
from conftest import experiment_text

from angio_sweep.cli import main as cli
from angio_sweep.sweep.backends import DaskBackend, Task
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.folder import read_manifest
from angio_sweep.sweep.provenance import sweep_attrs

TINY = experiment_text("ux", shape=24, replicates=2)


@pytest.fixture
def tiny(tmp_path) -> Path:
    path = tmp_path / "ux.toml"
    path.write_text(TINY)
    return path


def test_set_overrides_validate_like_the_file(tiny, capsys):
    assert (
        cli.main(
            ["validate", str(tiny), "--set", "params.mu=100", "--set", "grid.shape=[20,20]", "--set", "time.t_end=4e-2"]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "mu = 100.0" in out and "shape = [20, 20]" in out and "t_end = 0.04" in out

    assert cli.main(["validate", str(tiny), "--set", "params.mu=-1"]) == 2
    err = capsys.readouterr().err
    assert "--set params.mu=-1: 'params.mu': expected a number in [0, inf), got -1.0" in err

    assert cli.main(["plan", str(tiny), "--set", "grid.shape=[20,"]) == 2
    assert "--set grid.shape: not a TOML value" in capsys.readouterr().err
    assert cli.main(["run", str(tiny), "--set", "prams.mu=1"]) == 2
    assert "--set prams.mu: unknown section 'prams'" in capsys.readouterr().err
    assert cli.main(["validate", str(tiny), "--set", "params.mux=1"]) == 2
    assert "--set params.mux=1: unknown key 'params.mux' (did you mean 'mu'?)" in capsys.readouterr().err
    assert cli.main(["validate", str(tiny), "--set", "vegf.kind=linear"]) == 2  # bare word: a string
    assert "'vegf.slope' is required but missing (after --set vegf.kind=\"linear\")" in capsys.readouterr().err


def test_set_gives_new_run_ids_recorded_in_each_result_and_the_log(tiny, tmp_path, capsys):
    out_dir = tmp_path / "out"
    plain = {r.run_id for r in load_experiment(tiny).sweep.unique_runs}
    assert (
        cli.main(
            [
                "run",
                str(tiny),
                "--out",
                str(out_dir),
                "--serial",
                "--quiet",
                "--set",
                "params.mu=100",
                "--set",
                'stepper.name="semi-implicit"',
            ]
        )
        == 0
    )
    ids = {r["run_id"] for r in read_manifest(out_dir)["runs"]}
    assert len(ids) == 2 and not ids & plain
    for rid in ids:
        with xr.open_dataset(out_dir / f"{rid}.nc") as ds:
            assert ds.attrs["overrides"] == 'params.mu = 100; stepper.name = "semi-implicit"'
            assert json.loads(ds.attrs["config_json"])["params"]["mu"] == 100.0
    start = [
        json.loads(line) for line in (out_dir / "runlog.jsonl").read_text().splitlines() if '"sweep-start"' in line
    ][-1]
    assert start["overrides"] == ["params.mu=100", "stepper.name='semi-implicit'"]
    # an invocation with overrides has a folder of its own (sweep.invocation)
    assert load_experiment(tiny, ["params.mu=100"]).output_dir() == Path("results/ux+params.mu=100")
    assert load_experiment(tiny).output_dir() == Path("results/ux")


def test_run_dry_run_is_plan_and_writes_nothing(tiny, tmp_path, capsys):
    out_dir = tmp_path / "out"
    assert cli.main(["plan", str(tiny), "--out", str(out_dir), "--set", "params.mu=3"]) == 0
    plan = capsys.readouterr().out
    assert cli.main(["run", str(tiny), "--out", str(out_dir), "--dry-run", "--set", "params.mu=3"]) == 0
    dry = capsys.readouterr().out

    def strip(text):  # timings vary, and their widths
        return re.sub(r"\s+", " ", re.sub(r"[\d.]+m?s", "T", text))

    assert strip(dry) == strip(plan) and "2 missing" in dry and "cost: about" in dry
    assert not out_dir.exists()


def test_run_on_a_result_file_points_to_rerun(tiny, tmp_path, capsys):
    out_dir = tmp_path / "out"
    assert cli.main(["run", str(tiny), "--out", str(out_dir), "--serial", "--quiet"]) == 0
    result = next(out_dir.glob("*.nc"))
    assert cli.main(["run", str(result)]) == 2
    assert f"this is a result file, not an experiment file; use 'angio-sweep rerun {result}'" in capsys.readouterr().err
    odd = tmp_path / "result.toml"  # a netCDF file by any name
    odd.write_bytes(result.read_bytes())
    assert cli.main(["validate", str(odd)]) == 2 and "this is a result file" in capsys.readouterr().err


def test_rerun_reproduces_a_result_bitwise_and_never_overwrites(tiny, tmp_path, capsys):
    out_dir = tmp_path / "out"
    assert cli.main(["run", str(tiny), "--out", str(out_dir), "--serial", "--quiet", "--set", "params.mu=10"]) == 0
    result = next(out_dir.glob("*.nc"))
    before = result.read_bytes()
    assert cli.main(["rerun", str(result)]) == 0
    out = capsys.readouterr().out
    again = out_dir / "rerun" / result.name
    assert f"{again}: completed" in out and "every data variable bitwise equal" in out
    assert result.read_bytes() == before
    with xr.open_dataset(result) as a, xr.open_dataset(again) as b:
        assert set(a.data_vars) == set(b.data_vars)
        for name in a.variables:
            if name not in ("elapsed", "elapsed_cpu"):
                xr.testing.assert_identical(a[name], b[name])
        for key in ("config_json", "run_id", "experiment_file_text", "overrides"):
            assert a.attrs[key] == b.attrs[key]
        assert b.attrs["rerun_of"] == str(result.resolve())
    assert cli.main(["rerun", str(result)]) == 2
    assert "exists; remove it or choose another --out" in capsys.readouterr().err
    assert cli.main(["rerun", str(result), "--out", str(result)]) == 2
    assert "is the original result file" in capsys.readouterr().err
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    assert cli.main(["rerun", str(result), "--out", str(elsewhere), "--quiet"]) == 0
    assert (elsewhere / result.name).is_file() and capsys.readouterr().out == ""
    tampered = tmp_path / "tampered.nc"
    with xr.open_dataset(result) as ds:
        ds.load().assign_attrs(config_json="{}").to_netcdf(tampered)
    assert cli.main(["rerun", str(tampered)]) == 2
    assert "its attributes do not match their digest" in capsys.readouterr().err
    with xr.open_dataset(result) as ds:  # as a file written before attribute digests
        old = ds.load().assign_attrs(config_json="{}")
        del old.attrs["angio_sweep_attrs_digest"]
        old.to_netcdf(tampered)
    assert cli.main(["rerun", str(tampered)]) == 2
    assert "its configuration does not validate" in capsys.readouterr().err


def test_auto_mode_runs_a_small_sweep_serially_and_says_why(tiny, tmp_path, capsys):
    assert cli.main(["run", str(tiny), "--out", str(tmp_path / "out")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert (
        lines[0] == "ux: estimating the cost of 2 runs (earlier results, else short timing runs) to choose "
        "serial or dask ..."
    )
    first = lines[1]
    assert "2 to run serially in this process (about" in first
    assert "less than a local dask cluster's start-up pays back" in first


# --- dask: the dashboard and a lost worker (real local clusters: ~15-30 s each here) ----------


def _planned(path: Path, **overrides):
    experiment = load_experiment(path, [f"{k}={v}" for k, v in overrides.items()])
    return experiment, experiment.sweep.unique_runs[0]


def test_a_local_cluster_serves_its_dashboard_on_loopback_and_the_run_prints_it(tiny, tmp_path, capsys):
    out_dir = tmp_path / "out"
    assert cli.main(["run", str(tiny), "--out", str(out_dir), "--workers", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "on 1 local dask worker process" in lines[0]
    link = next(line for line in lines if line.startswith("dask dashboard: ")).split(": ", 1)[1]
    assert re.fullmatch(r"http://127\.0\.0\.1:\d+/status", link)

    backend = DaskBackend(lambda *a: None, workers=1)
    try:
        assert backend.dashboard_link.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(backend.dashboard_link, timeout=30) as response:
            assert response.status == 200
        assert backend.cluster.scheduler.address.startswith("tcp://127.0.0.1:")
    finally:
        backend.close()

    assert cli.main(["run", str(tiny), "--out", str(tmp_path / "out2"), "--workers", "1", "--no-dashboard"]) == 0
    assert "dask dashboard" not in capsys.readouterr().out


class _FakeClient:
    def __init__(self):
        self.workers = {"tcp://127.0.0.1:1": 1}

    def nthreads(self):
        return dict(self.workers)


def test_no_worker_for_the_stated_time_is_reported_once_with_the_runs_in_flight(tiny):
    experiment, planned = _planned(tiny)
    backend = DaskBackend.__new__(DaskBackend)  # the watchdog alone, on a fake client
    backend.client, backend.lost_after = _FakeClient(), 60.0
    backend._no_worker_since, backend._warned = None, False
    said: list[str] = []
    backend.on_warning = said.append
    handles = {object(): Task(planned, {})}
    backend.watch_workers(handles, now=0.0)
    backend.client.workers = {}  # the only worker died
    backend.watch_workers(handles, now=10.0)
    backend.watch_workers(handles, now=69.0)
    assert said == []
    backend.watch_workers(handles, now=70.5)
    backend.watch_workers(handles, now=100.0)
    assert len(said) == 1 and said[0].startswith("warning: no dask worker for 60 s")
    assert f"Runs in flight: {planned.run_id} (seed=0)" in said[0]
    backend.client.workers = {"tcp://127.0.0.1:2": 1}
    backend.watch_workers(handles, now=101.0)
    assert said[-1] == "a dask worker is back (1 now): the sweep goes on"


@pytest.mark.slow
def test_a_killed_worker_is_reported_and_its_run_finishes_when_one_returns(tiny):
    # a run of a few seconds (about 3 s on a fast core), so that it is still stepping when its worker is killed
    experiment, planned = _planned(
        tiny, **{"grid.shape": "[96,96]", "time.t_end": 30.0, "output.field_interval": 5.0, "output.cell_interval": 5.0}
    )
    said: list[str] = []
    # the nanny restarts a killed worker within about 0.5 s on a fast machine: a shorter threshold still sees the gap
    backend = DaskBackend(lambda *a: None, workers=1, dashboard=False, on_warning=said.append, lost_after=0.05)
    try:
        # compile in the worker first, so that the run is stepping when its worker is killed
        backend.client.submit(lambda: __import__("angio_sweep.simulation.simulate"), pure=False).result()
        task = Task(planned, sweep_attrs(experiment, planned))
        handles = {backend.submit(task): task}
        pid = next(iter(backend.client.run(os.getpid).values()))
        time.sleep(1.0)
        os.kill(pid, signal.SIGKILL)  # the nanny starts a new worker; the scheduler gives it the run again
        results, deadline = [], time.monotonic() + 240
        while not results and time.monotonic() < deadline:
            results = backend.wait(handles, timeout=0.1)
    finally:
        backend.close()
    assert results, f"no result; said: {said}"
    ((_, ds, error),) = results
    warning = next(text for text in said if text.startswith("warning: no dask worker"))
    assert planned.run_id in warning
    assert said[-1].startswith("a dask worker is back")
    # the run went on on the new worker (or, if the scheduler gave up on it, it is an error of this run)
    assert error is not None or ds.attrs["status"] == "completed"


def test_ctrl_c_says_what_finished_what_did_not_and_how_to_resume(tiny, tmp_path, capsys, monkeypatch):
    from angio_sweep.simulation import simulate

    real_run, calls = simulate.run, []

    def interrupted_second(config, **kw):
        calls.append(config)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_run(config, **kw)

    monkeypatch.setattr(simulate, "run", interrupted_second)
    out_dir = tmp_path / "out"
    assert cli.main(["run", str(tiny), "--out", str(out_dir), "--serial"]) == 130
    err = capsys.readouterr().err.strip().splitlines()[-1]
    second = load_experiment(tiny).sweep.unique_runs[1]
    assert err == (
        f"interrupted: 1 of 2 runs done (1 computed now, 0 kept from before); 1 in flight stopped, not "
        f"written ({second.run_id[:8]} {second.label}); 0 not started. The results so far are in "
        f"{out_dir}/; to resume, run the same command again: angio-sweep run {tiny} --out {out_dir} "
        f"--serial"
    )


def test_one_run_is_one_run_not_1_runs(tiny, tmp_path, capsys):
    single = tmp_path / "single.toml"
    single.write_text(TINY.replace("[sweep]\nreplicates = 2\n", ""))
    out_dir = tmp_path / "single"
    assert cli.main(["run", str(single), "--out", str(out_dir), "--serial", "--quiet"]) == 0
    assert cli.main(["status", str(out_dir)]) == 0
    assert cli.main(["plan", str(single), "--out", str(out_dir)]) == 0
    out = capsys.readouterr().out
    assert "experiment ux, 1 run over no axes" in out and f"{single}: 1 run -> {out_dir}/" in out
    assert "1 runs" not in out


def test_did_you_mean_for_a_scene_and_for_a_key_without_its_section(tiny, capsys):
    assert cli.main(["suggest", "tumor", "--tol", "0.01"]) == 2
    assert "unknown scene 'tumor' (did you mean 'tumour'?)" in capsys.readouterr().err
    assert cli.main(["validate", str(tiny), "--set", "mu=5"]) == 2
    assert "--set mu: unknown section 'mu' (did you mean 'params.mu'?)" in capsys.readouterr().err
    assert cli.main(["validate", str(tiny), "--set", "parms.mu=5"]) == 2
    assert "--set parms.mu: unknown section 'parms' (did you mean 'params'?)" in capsys.readouterr().err
