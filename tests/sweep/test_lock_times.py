"""The locks' timing, to the value: the default claim timeout and the unreadable-lock limit, a lock's age
from its mtime (a future mtime counts as now), and what a waiting runner says it waits for."""

from __future__ import annotations

import os
import time

import pytest

from angio_sweep.sweep import locks
from angio_sweep.sweep.locks import RunLocks

RID = "0123456789abcdef"


def test_a_lock_is_stale_after_ten_minutes_and_an_unreadable_one_after_one():
    assert locks.STALE_AFTER == 600.0 and locks.BREAK_STALE_AFTER == 60.0
    assert RunLocks.__init__.__defaults__[0] == 600.0  # type: ignore[index]


@pytest.mark.parametrize("seconds_ago", [0.9, 30.0])
def test_a_locks_age_is_the_time_since_its_mtime(tmp_path, seconds_ago):
    """Under a second counts too (the lower bound is tight; the upper one allows for a loaded machine)."""
    held = RunLocks(tmp_path)
    path = held.path(RID)
    path.write_text("{}")
    stamp = time.time() - seconds_ago
    os.utime(path, (stamp, stamp))
    assert seconds_ago - 0.05 <= held.age(path) < seconds_ago + 5


def test_a_future_mtime_counts_from_when_it_was_first_seen(tmp_path):
    held = RunLocks(tmp_path)
    path = held.path(RID)
    path.write_text("{}")
    stamp = time.time() + 0.9  # less than a second ahead
    os.utime(path, (stamp, stamp))
    assert 0.0 <= held.age(path) < 1.0


@pytest.mark.parametrize(("seconds_ago", "to_go"), [(100.0, 0), (1000.0, 0)])
def test_a_runner_waiting_for_an_unreadable_lock_says_when_it_takes_it_over(tmp_path, seconds_ago, to_go):
    held = RunLocks(tmp_path)
    path = held.path(RID)
    path.write_bytes(b"\x00 not a record")
    stamp = time.time() - seconds_ago
    os.utime(path, (stamp, stamp))
    assert held.waiting_for(RID) == (
        f"{RID}: an unreadable lock (.locks/{RID}.lock), taken over once unchanged for 60 s ({to_go} s to go)"
    )
