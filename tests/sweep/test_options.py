"""The sweep's options and result records: what a run's exit code is read from."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from angio_sweep.sweep.options import RunOutcome, SweepOptions, SweepResult


def _outcome(status: str, **kw) -> RunOutcome:
    return RunOutcome(run_id=status, path=Path(f"{status}.nc"), status=status, wall_time=0.0, **kw)


def test_failed_lists_every_run_that_did_not_complete():
    """``run`` exits 1 when this is not empty: failed runs (the model failed) and errors (nothing written)."""
    done, failed, error = _outcome("completed"), _outcome("failed"), _outcome("error")
    kept = _outcome("completed", skipped=True)
    assert SweepResult(Path("."), [done, failed, kept, error]).failed == [failed, error]
    assert SweepResult(Path("."), [done, kept]).failed == []


def test_an_outcome_says_it_was_computed_here_unless_told_otherwise():
    outcome = _outcome("completed")
    assert (outcome.skipped, outcome.by_other, outcome.label, outcome.failure_reason) == (False, False, "", "")
    with pytest.raises(dataclasses.FrozenInstanceError):
        outcome.status = "failed"  # type: ignore[misc]


def test_options_refuse_a_claim_timeout_that_is_not_finite_and_positive():
    for bad in (0.0, -5.0, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            SweepOptions(stale_after=bad)


def test_the_documented_defaults():
    """docs/howto/overrides.md: plain progress prints a line per run every 10 s; docs/howto/dask.md: no
    worker seen for 60 s while runs wait, and ``run`` says so; a local cluster serves its dashboard unless
    told not to; mode auto estimates the cost first."""
    options = SweepOptions()
    assert options.progress_every == 10.0
    assert options.lost_after == 60.0
    assert options.estimate is True and options.mode == "auto" and options.dashboard is True


def test_the_runner_looks_at_its_runs_twice_a_second():
    """``poll``: how long the runner waits for a result (or sleeps while another runner holds the runs left)
    before it looks at its workers, locks and progress again; a finished run is taken within half a second."""
    assert SweepOptions().poll == 0.5
