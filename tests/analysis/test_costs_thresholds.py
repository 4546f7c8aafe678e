"""analysis.costs and analysis.thresholds on real folders: a tiny sweep, and a search on a stand-in model."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime

import numpy as np
import pytest
import xarray as xr
from test_sensitivity import EXPLORE, fake_model, write

from angio_sweep.analysis import costs, thresholds
from angio_sweep.cli import main as cli
from angio_sweep.sweep.runfile import read_run, write_run

# --- costs from a crafted run log and run files, to the value -------------------------------------------


def _log(folder, events):
    """A run log of (seconds, event, fields) lines; the times in seconds after 2026-01-01 00:00 UTC."""
    lines = []
    for seconds, event, fields in events:
        time = datetime.fromtimestamp(1767225600 + seconds, UTC).isoformat(timespec="milliseconds")
        lines.append(json.dumps({"time": time, "event": event, **fields}))
    (folder / "runlog.jsonl").write_text("\n".join(lines) + "\n")


def _runs(folder, runs):
    """Run files of (status, elapsed per snapshot, wall_time, cpu_time or None)."""
    for i, (status, elapsed, wall, cpu) in enumerate(runs):
        attrs = {"status": status, "wall_time": wall, **({} if cpu is None else {"cpu_time": cpu})}
        write_run(xr.Dataset({"elapsed": ("time", np.asarray(elapsed, float))}, attrs=attrs), folder / f"r{i}.nc")


def test_costs_of_two_sweeps_the_second_stopped_before_its_end(tmp_path):
    """Wall: first sweep-start to the last run's finish (after the last sweep-end); rounds: each sweep's own span;
    slots: the most any backend-ready event names; compute: the last elapsed of the completed runs only."""
    _log(
        tmp_path,
        [
            (0, "sweep-start", {}),
            (1, "backend-ready", {"slots": 2}),
            (40, "finish", {}),
            (100, "sweep-end", {}),
            (200, "sweep-start", {}),
            (201, "backend-ready", {}),  # a runner that does not say: 1 slot
            (300, "finish", {}),
        ],
    )
    _runs(
        tmp_path,
        [
            ("completed", [0.0, 4.0, 10.0], 12.0, 500.0),
            ("failed", [0.0, 1000.0], 1000.0, 1000.0),  # between completed ones: left out, the others counted
            ("completed", [0.0, 20.0], 23.0, 700.0),
        ],
    )
    c = costs.folder_costs(tmp_path)
    assert c == {
        "folder": str(tmp_path),
        "runs": 2,
        "slots": 2,
        "wall": pytest.approx(300.0),
        "rounds": pytest.approx(100.0 + 100.0),
        "sum_elapsed": 30.0,
        "sum_wall_time": 35.0,
        "sum_cpu": 1200.0,
        "overhead_elapsed": pytest.approx((2 * 300.0 - 30.0) / 2),
        "overhead_wall_time": pytest.approx((2 * 300.0 - 35.0) / 2),
        "mean_cpu": 600.0,
    }
    assert costs.report(c) == (
        f"{tmp_path}: 2 completed runs on 2 slot(s); wall 300 s (5.0 min; inside sweeps 200 s)\n"
        "  compute: sum of elapsed 30 s, of wall_time 35 s; CPU of the computing threads 1200 s (600.00 s a run)\n"
        "  overhead per run: 285.00 s (slots x wall - sum of elapsed), 282.50 s (slots x wall - sum of wall_time)\n"
        "  on 2 idle core(s) the CPU time alone would take 10.0 min"
    )


def test_costs_of_a_sweep_whose_last_run_ends_with_it_and_a_start_that_ran_nothing(tmp_path):
    """A finish at the sweep-end's very time adds no end; a sweep-start with no end adds no round; no run file
    and a backend-ready event that names no slots: no runs, one slot, the overhead over one run."""
    events = [(10, "sweep-start", {}), (11, "backend-ready", {}), (50, "finish", {}), (50, "sweep-end", {})]
    _log(tmp_path, [*events, (90, "sweep-start", {})])
    c = costs.folder_costs(tmp_path)
    assert (c["runs"], c["slots"], c["wall"], c["rounds"]) == (0, 1, pytest.approx(40.0), pytest.approx(40.0))
    assert c["overhead_elapsed"] == c["overhead_wall_time"] == pytest.approx(40.0)
    assert (c["sum_elapsed"], c["sum_cpu"], c["mean_cpu"]) == (0, 0, 0)


def test_costs_of_a_folder_without_a_log_or_an_end_and_a_run_without_cpu_time(tmp_path):
    _runs(tmp_path, [("completed", [0.0, 5.0], 6.0, None)])
    c = costs.folder_costs(tmp_path)
    assert math.isnan(c["wall"]) and c["rounds"] == 0 and (c["runs"], c["slots"]) == (1, 1)
    assert math.isnan(c["sum_cpu"])  # not recorded: unknown, not zero
    _log(tmp_path, [(0, "sweep-start", {}), (30, "finish", {})])  # killed before its sweep-end
    c = costs.folder_costs(tmp_path)
    assert (c["wall"], c["rounds"]) == (pytest.approx(30.0), pytest.approx(30.0))
    _log(tmp_path, [(30, "finish", {}), (40, "sweep-end", {})])  # no start: no span
    assert math.isnan(costs.folder_costs(tmp_path)["wall"])


def test_costs_of_folders_that_do_not_exist_name_the_first(tmp_path, capsys):
    assert cli.main(["costs", str(tmp_path), str(tmp_path / "first"), str(tmp_path / "second")]) == 2
    assert capsys.readouterr().err == f"error: {tmp_path / 'first'}: not a results folder (no such directory)\n"


def test_costs_add_up_the_runs_of_a_folder(experiment_file, tmp_path, capsys):
    out = tmp_path / "out"
    path = experiment_file(name="costs", replicates=2)
    assert cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    c = costs.folder_costs(out)
    runs = [read_run(p) for p in sorted(out.glob("*.nc"))]
    assert (c["runs"], c["slots"]) == (2, 1)
    assert c["sum_elapsed"] == pytest.approx(sum(float(ds["elapsed"].values[-1]) for ds in runs), rel=1e-12)
    assert c["sum_wall_time"] == pytest.approx(sum(float(ds.attrs["wall_time"]) for ds in runs), rel=1e-12)
    # the sweep's span holds its runs: slots x wall - their wall times is what the runner spent
    assert c["wall"] >= max(float(ds.attrs["wall_time"]) for ds in runs) > 0
    assert c["overhead_wall_time"] == pytest.approx((c["wall"] - c["sum_wall_time"]) / 2)
    assert cli.main(["costs", str(out)]) == 0
    assert "2 completed runs on 1 slot(s)" in capsys.readouterr().out
    assert cli.main(["costs", str(tmp_path / "nowhere")]) == 2


def test_a_deterministic_model_has_its_replicate_band_on_the_bracket(tmp_path, monkeypatch, capsys):
    """mass = a1 * a2 for every seed: every replicate agrees, so the band is the final bracket itself."""
    monkeypatch.setattr("angio_sweep.simulation.simulate.run", fake_model(lambda a1, a2, a3: a1 * a2))
    out = tmp_path / "out"
    assert cli.main(["run", str(write(tmp_path, EXPLORE)), "--out", str(out), "--serial", "--quiet"]) == 0
    table = xr.open_dataset(out / "analysis" / "explore.nc").load()
    band = thresholds.replicate_band(out, table)
    assert list(band) == [str(v) for v in table["search"].values.tolist()]
    for i, (low, high) in enumerate(band.values()):
        assert (low, high) == (table["low"].values[i], table["high"].values[i])
    capsys.readouterr()
    assert cli.main(["thresholds", str(out)]) == 0
    assert capsys.readouterr().out.count("replicates disagree within") == 2
    # the same folder read as a search still running (no table yet): the bracket so far holds the threshold
    (out / "analysis" / "explore.nc").unlink()
    assert cli.main(["thresholds", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and all("(running)" in line and "bracket so far" in line for line in lines)
    so_far = thresholds.bracket_so_far(out, "mass", 0.004, 4.0, "params.a1", "params.a2")
    for a2, exact in ((1.0, 4.0), (2.0, 2.0)):
        below, above, _ = so_far[str(a2)]
        assert below < exact <= above and math.isfinite(below)
