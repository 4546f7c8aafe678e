"""``angio-sweep status``'s report, line by line, on folders built by hand: counts, running runs and their
holder, result files of no run (the first five named), derived files, the last event."""

from __future__ import annotations

import os

import pytest

from angio_sweep.sweep.locks import RunLocks
from angio_sweep.sweep.runlog import RunLog
from angio_sweep.sweep.status import status_lines

RIDS = [f"{i:016x}" for i in range(3)]
OTHERS = "  {n} result file{s} not in this sweep (an earlier configuration?): {names}"


def manifest(n: int = 3) -> dict:
    runs = [{"run_id": rid, "index": [i], "coords": {"seed": i}} for i, rid in enumerate(RIDS[:n])]
    return {"experiment": "tiny", "dims": ["seed"], "shape": [n], "runs": runs}


def test_a_folder_without_results_counts_every_run_missing(tmp_path):
    assert status_lines(tmp_path, manifest()) == [
        f"{tmp_path}/: experiment tiny, 3 runs over seed 3",
        "  0 completed, 0 failed, 0 running, 3 missing",
    ]


def test_a_claimed_run_is_running_and_names_its_holder(tmp_path):
    locks = RunLocks(tmp_path)
    assert locks.try_lock(RIDS[1])[0]
    try:
        lines = status_lines(tmp_path, manifest())
    finally:
        locks.release_all()
    assert lines[1] == "  0 completed, 0 failed, 1 running, 2 missing"
    assert lines[2].startswith(f"  running  {RIDS[1]}  seed=1  (claimed by pid {os.getpid()} on ")
    assert len(lines) == 3


@pytest.mark.parametrize(
    ("n", "expected"),
    [
        (1, OTHERS.format(n=1, s="", names="a.nc")),
        (5, OTHERS.format(n=5, s="s", names="a.nc, b.nc, c.nc, d.nc, e.nc")),
        (6, OTHERS.format(n=6, s="s", names="a.nc, b.nc, c.nc, d.nc, e.nc ...")),
    ],
)
def test_result_files_of_no_run_are_counted_and_the_first_five_named(tmp_path, n, expected):
    for name in "abcdef"[:n]:
        (tmp_path / f"{name}.nc").write_bytes(b"")
    assert status_lines(tmp_path, manifest())[2:] == [expected]


@pytest.mark.parametrize(("n", "text"), [(1, "1 file"), (2, "2 files")])
def test_figures_are_counted(tmp_path, n, text):
    (tmp_path / "figures").mkdir()
    for i in range(n):
        (tmp_path / "figures" / f"f{i}.png").write_bytes(b"")
    assert status_lines(tmp_path, manifest())[2:] == [f"  derived (not runs): figures/ ({text})"]


def test_the_last_event_of_the_run_log_is_shown_with_the_count(tmp_path):
    log = RunLog(tmp_path, "me")
    log.append("started", durable=False)
    log.append("finished", durable=False)
    last = status_lines(tmp_path, manifest())[-1]
    assert last.startswith("  last event: finished at ") and last.endswith(" (2 events in the run log)")
