"""Forged and damaged lock files, bad claim timeouts and a lost dask scheduler: never a crash, never a hang.

A lock file may hold anything (a crash mid-write, a disk error, a hand edit): each is either a
holder or unreadable garbage, and either way taken over once it has not changed for the timeout.
"""

from __future__ import annotations

import json
import math
import os
import re
import time

import pytest

from angio_sweep.sweep.backends import DaskBackend, SchedulerLost
from angio_sweep.sweep.locks import MIN_STALE_AFTER, PID_LIMIT, RunLocks, pid_alive, timeout_problem, valid_pid
from angio_sweep.sweep.runner import SweepOptions

HOST = os.uname().nodename

FORGED = {
    "binary": b"\xff\xfe\x00\x9c garbage",
    "json-list": b"[1, 2, 3]",
    "json-string": b'"a string"',
    "json-null": b"null",
    "json-number": b"42",
    "truncated-record": b'{"host": "h", "pid": 1',
    "deep-nesting": b"[" * 100_000,
    "pid-2**70": json.dumps({"host": HOST, "pid": 2**70, "token": "t"}).encode(),
    "pid-negative": json.dumps({"host": HOST, "pid": -1, "token": "t"}).encode(),
    "pid-zero": json.dumps({"host": HOST, "pid": 0, "token": "t"}).encode(),
    "pid-bool": json.dumps({"host": HOST, "pid": True, "token": "t"}).encode(),
    "pid-string": json.dumps({"host": HOST, "pid": "123", "token": ["a", "list"]}).encode(),
}


def forge(locks: RunLocks, rid: str, content: bytes, age: float = 0.0) -> None:
    path = locks.path(rid)
    path.write_bytes(content)
    when = time.time() - age
    os.utime(path, (when, when))


@pytest.mark.parametrize("kind", sorted(FORGED))
def test_a_forged_lock_is_kept_while_fresh_and_taken_over_after_the_timeout(tmp_path, kind):
    locks = RunLocks(tmp_path, stale_after=30)
    forge(locks, "r", FORGED[kind])
    assert locks.try_lock("r") == (False, None), "a fresh lock of any content is left to its writer"
    assert locks.is_locked("r") is not None
    assert locks.waiting_for("r").startswith("r: ")  # says what it waits for, whatever the content
    forge(locks, "r", FORGED[kind], age=31)
    taken, reason = locks.try_lock("r")
    assert taken and reason, f"a {kind} lock unchanged for the timeout is taken over"
    assert locks.holder("r")["token"] == locks.token


def test_a_lock_holding_no_object_reads_as_unreadable(tmp_path):
    locks = RunLocks(tmp_path)
    for kind in ("binary", "json-list", "json-string", "json-null", "json-number", "deep-nesting"):
        forge(locks, "r", FORGED[kind])
        assert locks.holder("r") == {}, kind


def test_garbage_is_stale_after_the_claim_timeout_when_it_is_shorter_than_a_minute(tmp_path):
    locks = RunLocks(tmp_path, stale_after=5)
    forge(locks, "r", b"null", age=6)
    taken, reason = locks.try_lock("r")
    assert taken and "unreadable lock older than 5 s" in reason


def test_a_pid_that_cannot_be_one_is_never_looked_up():
    for pid in (2**70, PID_LIMIT, 0, -1, True, "1", None, 1.5):
        assert not valid_pid(pid)
        with pytest.raises(ValueError):
            pid_alive(pid)
    assert valid_pid(os.getpid()) and pid_alive(os.getpid())


def test_a_future_mtime_counts_as_now_and_the_lock_goes_stale_by_this_runners_clock(tmp_path, monkeypatch):
    locks = RunLocks(tmp_path, stale_after=10)
    forge(locks, "r", json.dumps({"host": "elsewhere", "pid": 5, "token": "t"}).encode(), age=-86400)
    clock = [1000.0]
    monkeypatch.setattr(time, "monotonic", lambda: clock[0])
    assert locks.try_lock("r") == (False, None), "first seen: counts as a heartbeat now"
    clock[0] += 9
    assert locks.try_lock("r") == (False, None)
    clock[0] += 2
    taken, reason = locks.try_lock("r")
    assert taken and "no heartbeat for 11 s" in reason


def test_a_future_mtime_that_changes_is_a_heartbeat(tmp_path, monkeypatch):
    locks = RunLocks(tmp_path, stale_after=10)
    record = json.dumps({"host": "elsewhere", "pid": 5, "token": "t"}).encode()
    forge(locks, "r", record, age=-86400)
    clock = [1000.0]
    monkeypatch.setattr(time, "monotonic", lambda: clock[0])
    assert not locks.try_lock("r")[0]
    clock[0] += 9
    forge(locks, "r", record, age=-86401)  # its holder's heartbeat (its clock is ahead)
    clock[0] += 9
    assert locks.try_lock("r") == (False, None), "changed since first seen: its age counts from the change"


def test_a_forged_break_file_in_the_future_does_not_block_a_takeover(tmp_path, monkeypatch):
    locks = RunLocks(tmp_path, stale_after=10)
    forge(locks, "r", b"null", age=100)
    breaker = locks.dir / "r.break"
    breaker.write_text("")
    future = time.time() + 86400
    os.utime(breaker, (future, future))
    clock = [1000.0]
    monkeypatch.setattr(time, "monotonic", lambda: clock[0])
    assert locks.try_lock("r") == (False, None)
    clock[0] += 11
    assert not locks.try_lock("r")[0]  # this look removes the dead breaker's file
    taken, _ = locks.try_lock("r")
    assert taken


@pytest.mark.parametrize("bad", [-5, 0, -0.0, math.nan, math.inf, -math.inf, True, "10"])
def test_a_claim_timeout_must_be_finite_and_positive(tmp_path, bad):
    with pytest.raises(ValueError, match="stale_after: expected a finite number of seconds > 0"):
        RunLocks(tmp_path, stale_after=bad)
    with pytest.raises(ValueError, match="stale_after"):
        SweepOptions(stale_after=bad)
    assert not (tmp_path / ".locks").exists()


def test_the_command_lines_claim_timeout_needs_several_heartbeats():
    assert timeout_problem(600.0) is None and timeout_problem(MIN_STALE_AFTER) is None
    for bad in (-5.0, 0.0, math.nan, math.inf, 1.0):
        assert "--claim-timeout: expected a finite number of seconds >= 4" in timeout_problem(bad)


# --- a lost dask scheduler -------------------------------------------------------------------------------


class FakeClient:
    def __init__(self, status="running"):
        self.status = status

    def nthreads(self):
        if self.status != "running":
            raise OSError("no scheduler")
        return {"w": 1}


def fake_backend(status="running") -> DaskBackend:
    """A DaskBackend around a fake client: its scheduler bookkeeping without a cluster."""
    import queue

    backend = DaskBackend.__new__(DaskBackend)
    backend.client = FakeClient(status)
    backend.scheduler_name = "at tcp://127.0.0.1:1"
    backend.scheduler_lost_after = 60.0
    backend._disconnected_since = None
    backend._no_worker_since = None
    backend._warned = False
    backend.lost_after = 60.0
    backend.on_warning = lambda text: None
    backend._done = queue.Queue()
    return backend


def test_a_closed_client_is_a_lost_scheduler_at_once():
    backend = fake_backend("closed")
    with pytest.raises(SchedulerLost, match=re.escape("lost the dask scheduler at tcp://127.0.0.1:1")):
        backend.wait({}, timeout=0.01)


def test_a_reconnecting_client_is_given_a_bound_then_the_scheduler_is_lost():
    backend = fake_backend("connecting")
    backend.check_scheduler(now=0.0)
    backend.check_scheduler(now=59.0)
    with pytest.raises(SchedulerLost, match="client connecting for 60 s"):
        backend.check_scheduler(now=60.0)


def test_a_reconnected_client_goes_on():
    backend = fake_backend("connecting")
    backend.check_scheduler(now=0.0)
    backend.client.status = "running"
    backend.check_scheduler(now=59.0)
    backend.client.status = "connecting"
    backend.check_scheduler(now=100.0)  # the bound counts from this disconnection
    with pytest.raises(SchedulerLost):
        backend.check_scheduler(now=160.0)


def test_runs_cancelled_by_a_lost_connection_are_not_run_errors():
    class Cancelled(Exception):
        reason = "scheduler-connection-lost"

    class Future:
        def result(self):
            raise Cancelled("k cancelled")

    backend = fake_backend("connecting")
    future = Future()
    backend._done.put(future)
    with pytest.raises(SchedulerLost, match="the runs in flight were cancelled"):
        backend.wait({future: None}, timeout=0.01)


def test_a_worker_error_is_still_an_error_of_its_run():
    class Future:
        def result(self):
            raise RuntimeError("worker died")

    backend = fake_backend("running")
    future = Future()
    backend._done.put(future)
    [(handle, ds, error)] = backend.wait({future: None}, timeout=0.01)
    assert handle is future and ds is None and "worker died" in str(error)


def test_a_waiting_runner_says_which_lock_it_waits_for_and_when_it_is_stale(tmp_path, experiment_file):
    import io

    from angio_sweep.sweep.experiment import load_experiment
    from angio_sweep.sweep.runner import run_sweep

    path = experiment_file(name="one")
    experiment = load_experiment(path)
    rid = experiment.sweep.unique_runs[0].run_id
    other = RunLocks(tmp_path / "out", runner="elsewhere:1:other")
    assert other.try_lock(rid) == (True, None)  # alive (this process's pid), never refreshed: stale after 2 s
    stream = io.StringIO()
    result = run_sweep(
        experiment, SweepOptions(out_dir=tmp_path / "out", mode="serial", stale_after=2.0, stream=stream, live=False)
    )
    text = stream.getvalue()
    assert f"waiting for 1 run that other runners hold: {rid}: held by elsewhere:1:other (last heartbeat " in text
    assert "taken over after 2 s without one)" in text
    assert [o.status for o in result.outcomes] == ["completed"]


def test_status_names_an_unreadable_lock_as_such(tmp_path, capsys):
    from angio_sweep.cli import main as cli
    from angio_sweep.sweep.atomic import write_json_atomic
    from angio_sweep.sweep.experiment import load_experiment
    from angio_sweep.sweep.folder import MANIFEST, build_manifest

    path = tmp_path / "one.toml"
    path.write_text('[experiment]\nname = "one"\nscene = "tumour"\n[grid]\nshape = [16, 16]\n[time]\nt_end = 0.02\n')
    experiment = load_experiment(path)
    out = tmp_path / "out"
    locks = RunLocks(out)
    write_json_atomic(out / MANIFEST, build_manifest(experiment))
    forge(locks, experiment.sweep.unique_runs[0].run_id, b"null")
    assert cli.main(["status", str(out)]) == 0
    assert (
        "(an unreadable lock file: being written, or garbage taken over once unchanged for a minute)"
        in capsys.readouterr().out
    )
