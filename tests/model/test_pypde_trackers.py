"""py-pde's trackers beside the cell tracker: from Python and from an experiment file's [trackers]."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import experiment_text

from angio_sweep.api import run_scene
from angio_sweep.config.messages import ConfigError
from angio_sweep.sweep.experiment import load_experiment

TINY = {"grid": {"shape": [16, 16]}, "time": {"t_end": 0.02}, "output": {"field_interval": 0.01, "cell_interval": 0.01}}

FILE = experiment_text("trackers")


def test_a_pypde_tracker_sees_the_state_at_its_interval_and_changes_nothing():
    from pde.trackers import DataTracker

    seen = DataTracker(lambda state, t: float(state.data[0].mean()), interrupts=0.01)
    with_tracker = run_scene("tumour", trackers=[seen], **TINY)
    plain = run_scene("tumour", **TINY)
    assert with_tracker.attrs["status"] == "completed"
    assert seen.times == pytest.approx([0.0, 0.01, 0.02])  # its own interval, and py-pde's call at the end time
    assert np.array_equal(with_tracker["f"].values, plain["f"].values)
    assert np.array_equal(with_tracker["position"].values, plain["position"].values)


def test_a_tracker_that_stops_the_run_makes_it_a_failed_run_that_says_so():
    from pde.trackers import SteadyStateTracker

    stopper = SteadyStateTracker(interrupts=0.004, atol=1e9, rtol=1e9)  # "steady" at its second look
    ds = run_scene("tumour", trackers=[stopper], **{**TINY, "time": {"t_end": 0.1}})
    assert ds.attrs["status"] == "failed" and ds.attrs["failure_step"] < 50
    assert ds.attrs["failure_reason"].startswith("stopped by a py-pde tracker (Reached stationary state")


def test_trackers_named_in_an_experiment_file_run_with_every_run_and_keep_the_run_ids(tmp_path):
    from angio_sweep.sweep.runfile import read_run
    from angio_sweep.sweep.runner import SweepOptions, run_sweep

    plain = tmp_path / "plain.toml"
    plain.write_text(FILE)
    tracked = tmp_path / "tracked.toml"
    tracked.write_text(FILE + "[trackers]\nsteady_state = { interval = 0.01, atol = 1e-30 }\n")
    experiment = load_experiment(tracked)
    assert [t.text() for t in experiment.trackers] == ["steady_state (interval 0.01, atol = 1e-30)"]
    assert [r.run_id for r in experiment.sweep.unique_runs] == [
        r.run_id for r in load_experiment(plain).sweep.unique_runs
    ]
    result = run_sweep(experiment, SweepOptions(out_dir=tmp_path / "out", mode="serial", quiet=True))
    ds = read_run(result.outcomes[0].path)
    assert (
        ds.attrs["status"] == "completed" and ds.attrs["pypde_trackers"] == "steady_state (interval 0.01, atol = 1e-30)"
    )


@pytest.mark.parametrize(
    "section, message",
    [
        (
            "steady_stat = { interval = 1.0 }",
            "'trackers.steady_stat': not a py-pde tracker (did you mean 'steady_state'?); py-pde's registered trackers: ",
        ),
        (
            "progress = { interval = -1.0 }",
            "'trackers.progress.interval': expected a positive number of time units, got -1.0",
        ),
        ("progress = 3", "'trackers.progress': expected a table such as { interval = 1.0 }, got 3"),
        (
            "steady_state = { interval = 1.0, tolerance = 1e-3 }",
            "'trackers.steady_state': py-pde's 'steady_state' tracker does not take these arguments: ",
        ),
    ],
)
def test_bad_trackers_are_errors_that_name_the_file_and_the_key(tmp_path, section, message):
    path = tmp_path / "bad.toml"
    path.write_text(FILE + "[trackers]\n" + section + "\n")
    with pytest.raises(ConfigError) as err:
        load_experiment(path)
    assert message in str(err.value) and str(path) in str(err.value)
