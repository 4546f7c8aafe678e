"""The run log's writes: each line flushed to the disk unless told otherwise, and the file's mode."""

from __future__ import annotations

import os
import stat

import pytest

from angio_sweep.sweep import runlog
from angio_sweep.sweep.runlog import RunLog, read_log


@pytest.fixture
def synced(monkeypatch):
    seen = []
    real = os.fsync
    monkeypatch.setattr(runlog.os, "fsync", lambda fd: (seen.append(fd), real(fd)))
    return seen


def test_a_log_line_is_flushed_to_the_disk_by_default(tmp_path, synced):
    RunLog(tmp_path, "me").append("started", run_id="r1")
    assert len(synced) == 1
    assert [(e["event"], e["runner"], e["run_id"]) for e in read_log(tmp_path)] == [("started", "me", "r1")]


def test_a_line_that_need_not_be_durable_is_not_flushed(tmp_path, synced):
    RunLog(tmp_path, "me").append("progress", durable=False)
    assert synced == []
    assert [e["event"] for e in read_log(tmp_path)] == ["progress"]


def test_the_log_is_written_by_its_owner_and_read_by_all(tmp_path):
    """Mode 0o644 (under the usual umask 022): other users of a shared results folder can read it."""
    old = os.umask(0o022)
    try:
        RunLog(tmp_path, "me").append("started")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / runlog.RUN_LOG).stat().st_mode) == 0o644
