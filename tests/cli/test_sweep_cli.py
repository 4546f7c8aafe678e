"""The sweep commands (validate, plan, run, status) and the combined dataset of the paper sweep."""

from __future__ import annotations

import json
import re
import types
from pathlib import Path

import pytest
import xarray as xr
from conftest import experiment_text

from angio_sweep.api import open_sweep
from angio_sweep.cli import main as cli  # the module
from angio_sweep.sweep.folder import read_manifest
from angio_sweep.sweep.runfile import read_run

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"

SWEEP = experiment_text("cli-sweep", replicates=2, axes=(("mu", "params.mu", [1.0, 10.0]),))


def downsized_paper_sweep(tmp_path: Path) -> Path:
    """experiments/paper-sweep.toml on a 16 x 16 grid to t = 0.02: the same axes, seconds to run."""
    text = (EXPERIMENTS / "paper-sweep.toml").read_text()
    for old, new in (
        ("shape = [256, 256]", "shape = [16, 16]"),
        ("t_end = 30.0", "t_end = 0.02"),
        ("field_interval = 1.0", "field_interval = 0.01"),
        ("cell_interval = 0.1", "cell_interval = 0.01"),
    ):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "paper-sweep-small.toml"
    path.write_text(text)
    return path


def test_validate_a_sweep_prints_axes_and_runs(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    assert cli.main(["validate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "valid, 4 runs -> results/cli-sweep/" in out
    assert "axis mu       (2) params.mu: 1, 10" in out and "axis seed     (2) seed: 0, 1" in out
    assert "run 1/4" in out and "mu=1 seed=0" in out and "... 1 more (--all prints them)" in out
    assert cli.main(["validate", str(path), "--all"]) == 0
    assert "run 4/4" in capsys.readouterr().out


def test_validate_the_paper_sweep(capsys):
    assert cli.main(["validate", str(EXPERIMENTS / "paper-sweep.toml")]) == 0
    out = capsys.readouterr().out
    assert "valid, 54 runs" in out and "vegf: none, linear, tumour" in out and "params.M: 0, 1" in out


def test_plan_run_status_cycle(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    out_dir = tmp_path / "out"
    assert cli.main(["plan", str(path), "--out", str(out_dir), "--runs"]) == 0
    plan = capsys.readouterr().out
    assert "4 runs" in plan and "0 completed, 0 failed, 0 running, 4 missing" in plan
    assert "timing runs of 100+ steps" in plan and "cost: about" in plan
    assert len(re.findall(r"missing\s+mu=", plan)) == 4
    assert not out_dir.exists()  # planning writes nothing

    assert cli.main(["run", str(path), "--out", str(out_dir), "--serial"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("sweep cli-sweep: 4 runs (mu 2 x seed 2)") and "4 to run serially" in lines[0]
    assert [line.split()[:2] for line in lines[1:5]] == [[f"[{i}/4]", "completed"] for i in range(1, 5)]
    assert "remaining 0, ETA 0s" in lines[4] and lines[5].endswith("4 completed")

    assert cli.main(["plan", str(path), "--out", str(out_dir)]) == 0
    plan = capsys.readouterr().out
    assert "4 completed, 0 failed, 0 running, 0 missing" in plan and "nothing to run" in plan

    (out_dir / f"{read_manifest(out_dir)['runs'][0]['run_id']}.nc").unlink()
    assert cli.main(["plan", str(path), "--out", str(out_dir)]) == 0
    plan = capsys.readouterr().out
    assert "3 completed, 0 failed, 0 running, 1 missing" in plan and "median of 3 earlier runs" in plan

    assert cli.main(["status", str(out_dir)]) == 0
    status = capsys.readouterr().out
    assert "experiment cli-sweep, 4 runs over mu 2 x seed 2" in status and "3 completed, 0 failed" in status
    assert "1 missing" in status and "last event: sweep-end" in status


def test_status_names_failures_and_foreign_files(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SWEEP + "[checks]\nf_lower = 0.99999\n")  # mu = 10 degrades f below this at once
    out_dir = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out_dir), "--serial", "--quiet"]) == 1
    assert capsys.readouterr().out == ""
    (out_dir / "0123456789abcdef.nc").write_bytes(b"older")
    assert cli.main(["status", str(path), "--out", str(out_dir)]) == 0
    status = capsys.readouterr().out
    assert re.search(r"failed\s+\w{16}\s+mu=10.0 seed=0\s+at step \d+: f = .* outside \[0.99999, 1.5\]", status)
    assert "1 result file not in this sweep" in status and "0123456789abcdef.nc" in status


def test_status_of_a_folder_without_manifest_exits_2(tmp_path, capsys):
    assert cli.main(["status", str(tmp_path)]) == 2
    assert "no sweep manifest" in capsys.readouterr().err


def test_run_rejects_zero_workers(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    assert cli.main(["run", str(path), "--workers", "0", "--out", str(tmp_path / "o")]) == 2
    assert "--workers" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_run_rejects_zero_threads(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    assert cli.main(["run", str(path), "--threads", "0", "--out", str(tmp_path / "o")]) == 2
    assert "--threads: expected an integer >= 1, got 0" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_serial_runs_get_the_numba_threads_asked_for(monkeypatch):
    import numba

    from angio_sweep.sweep import backends

    seen = []
    monkeypatch.setattr(backends, "compute_run", lambda *args: seen.append(numba.get_num_threads()))
    task = backends.Task(planned=types.SimpleNamespace(run_id="r", config=None, budget=None), attrs={})
    before = numba.get_num_threads()
    try:
        most = min(2, numba.config.NUMBA_NUM_THREADS)
        for threads, expected in ((2, most), (1, 1), (None, 1)):  # None leaves the count as it is
            backend = backends.SerialBackend(lambda *a: None, threads)
            backend.submit(task)
            assert backend.wait([task], 1.0)[0][2] is None
            assert seen[-1] == expected
    finally:
        numba.set_num_threads(before)


def test_paper_sweep_opens_labelled_and_selects_the_single_run(tmp_path, capsys):
    path = downsized_paper_sweep(tmp_path)
    out_dir = tmp_path / "paper"
    assert cli.main(["run", str(path), "--out", str(out_dir), "--serial", "--quiet"]) == 0
    manifest = json.loads((out_dir / "sweep.json").read_text())
    assert manifest["dims"] == ["mu", "M", "vegf", "seed"] and manifest["shape"] == [3, 2, 3, 3]

    ds = open_sweep(out_dir)
    assert ds.f.dims == ("mu", "M", "vegf", "seed", "time", "y", "x")
    assert ds.position.dims == ("mu", "M", "vegf", "seed", "cell_time", "cell", "axis")
    assert ds.status.dims == ("mu", "M", "vegf", "seed") and bool((ds.status == "completed").all())
    assert list(ds.vegf.values) == ["none", "linear", "tumour"] and list(ds.seed.values) == [0, 1, 2]
    assert (ds.vegf.attrs["long_name"], ds.seed.attrs["long_name"]) == ("VEGF profile", "random seed")
    assert ds.M.attrs["long_name"].startswith("M: mobility of fibronectin") and "units" not in ds.M.attrs
    assert ds.M.attrs["model_units"] == "length unit^2/time unit" and "units" not in ds.f.attrs
    assert ds.f.chunks is not None  # lazily read through dask

    point = ds.sel(mu=10, M=1, vegf="tumour", seed=0)
    single = read_run(out_dir / f"{point.run_id.item()}.nc")
    assert single.attrs["sweep_vegf"] == "tumour" and single.attrs["param_mu"] == 10.0
    assert single.attrs["param_M"] == 1.0 and single.attrs["seed"] == 0 and single.attrs["vegf_kind"] == "gaussian"
    per_run = ("status", "failure_reason", "failure_step", "wall_time", "run_id")
    xr.testing.assert_equal(point.drop_vars([*per_run, "mu", "M", "vegf", "seed"]).load(), single)
    assert ds.attrs["scene"] == "tumour" and "param_mu" not in ds.attrs  # what varies is a coordinate

    by_file = open_sweep(path, out_dir=out_dir)  # the experiment file finds the same folder
    xr.testing.assert_identical(by_file.drop_attrs(), ds.drop_attrs())


@pytest.mark.slow
def test_bench_sweep_runs_reduced_and_says_so(capsys):
    assert (
        cli.main(
            [
                "bench-sweep",
                "--grid",
                "16",
                "--t-end",
                "0.02",
                "--replicates",
                "1",
                "--subset",
                "mu=10",
                "--subset",
                "vegf=none,tumour",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "4 runs (mu 1 x M 2 x vegf 2 x seed 1)" in out and "REDUCED sweep" in out
    for piece in ("serial", "dask x 2", "speed-up", "overhead/run", "size/run", "EXTRAPOLATED", "ms/step"):
        assert piece in out


@pytest.mark.slow
def test_bench_scale_prints_every_figure_beside_its_baseline(capsys):
    assert cli.main(["bench-scale", "--runs", "4", "--real", "2"]) == 0
    out = capsys.readouterr().out
    for piece in (
        "runner overhead per run (2, baseline: to_netcdf writer)",
        "runner overhead per run (2)",
        "CPU per run file, as written",
        "CPU per bare netCDF4 file",
        "status (4)",
        "open_sweep (4)",
        "open_sweep RSS growth (4)",
        "re-run complete (4)",
    ):
        assert piece in out
    floor = float(out.split("CPU per bare netCDF4 file")[1].split("ms")[0])
    assert floor > 0.0


@pytest.mark.slow
def test_unreachable_scheduler_exits_2(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    assert cli.main(["run", str(path), "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: cannot reach the dask scheduler at tcp://127.0.0.1:9")
    assert not (tmp_path / "o").exists()  # nothing created: no folder, manifest or run log
