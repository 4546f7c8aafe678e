"""locks + runner under concurrency: the rules that keep two runners from computing, releasing or writing
each other's runs. Each assertion message names the rule it holds ("rule: ..."), so a failure says which
guarantee a change broke, not just which line.

The other runner is played in-process by a second ``RunLocks`` (its own token, as a second process has),
driven from inside the first runner's model call: deterministic, no sleeps racing a scheduler.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import experiment_text

from angio_sweep.simulation import simulate
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.locks import BREAK_STALE_AFTER, LOCKS_DIR, RunLocks, pid_alive
from angio_sweep.sweep.provenance import sweep_attrs
from angio_sweep.sweep.runfile import read_run, run_path, write_run
from angio_sweep.sweep.runlog import read_log
from angio_sweep.sweep.runner import SweepOptions, run_sweep

TWO_RUNS = experiment_text("locks", replicates=2)


def age(path: Path, seconds: float) -> None:
    old = time.time() - seconds
    os.utime(path, (old, old))


def token_of(locks: RunLocks, rid: str) -> str | None:
    record = locks.holder(rid)
    return None if record is None else record.get("token")


def race(contenders: list[RunLocks], rid: str) -> list[bool]:
    """All contenders call try_lock(rid) at once (a barrier); who got it."""
    barrier = threading.Barrier(len(contenders))
    got = [False] * len(contenders)

    def contend(i):
        barrier.wait()
        got[i] = contenders[i].try_lock(rid)[0]

    threads = [threading.Thread(target=contend, args=(i,)) for i in range(len(contenders))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return got


# --- the lock files alone --------------------------------------------------------------------------


def test_two_locks_on_one_run_exactly_one_wins(tmp_path):
    for round_ in range(20):
        rid = f"r{round_}"
        contenders = [RunLocks(tmp_path) for _ in range(6)]
        got = race(contenders, rid)
        assert sum(got) == 1, f"rule: a run has exactly one holder at a time (round {round_}: {got})"
        winner = contenders[got.index(True)]
        assert token_of(winner, rid) == winner.token, "rule: the lock file names its one holder"
        assert [rid in c.held for c in contenders] == got, "rule: only the winner counts the run as held"


def test_a_stale_lock_is_taken_over_by_exactly_one_of_many(tmp_path):
    for round_ in range(20):
        rid = f"r{round_}"
        first = RunLocks(tmp_path)
        assert first.try_lock(rid) == (True, None)
        age(first.path(rid), 120)
        contenders = [RunLocks(tmp_path, stale_after=60) for _ in range(6)]
        got = race(contenders, rid)
        assert sum(got) == 1, f"rule: a stale lock is taken over by exactly one runner (round {round_}: {got})"
        assert token_of(first, rid) == contenders[got.index(True)].token, (
            "rule: after a takeover the lock file names the new holder"
        )


def test_a_fresh_lock_is_never_taken_over(tmp_path):
    a, b = RunLocks(tmp_path, stale_after=60), RunLocks(tmp_path, stale_after=60)
    assert a.try_lock("r") == (True, None)
    age(a.path("r"), 59)
    assert b.try_lock("r") == (False, None), "rule: a lock younger than stale_after with a live holder is kept"
    assert b.is_locked("r")["token"] == a.token, "rule: is_locked reports the live holder"
    assert b.clear_stale("r") is None and a.path("r").exists(), "rule: clear_stale leaves a live lock alone"


def test_release_after_takeover_leaves_the_new_holders_lock(tmp_path):
    old, new = RunLocks(tmp_path), RunLocks(tmp_path, stale_after=60)
    assert old.try_lock("r") == (True, None)
    age(old.path("r"), 120)
    taken, reason = new.try_lock("r")
    assert taken and "no heartbeat" in reason, "rule: a lock without a heartbeat for stale_after is stale"
    old.release("r")
    assert token_of(new, "r") == new.token, "rule: a runner releases only its own lock (release after takeover)"
    old.release_all()
    assert token_of(new, "r") == new.token, "rule: a runner releases only its own lock (release_all after takeover)"
    new.release("r")
    assert new.holder("r") is None, "rule: a holder's release removes its lock"
    assert "r" not in new.held and "r" not in old.held, "rule: a released run is no longer counted as held"


def test_a_takeover_deletes_only_the_lock_it_judged_stale(tmp_path):
    """B judged A's lock stale; before B breaks it, C has taken it over: B must not delete C's lock."""
    a, b, c = RunLocks(tmp_path), RunLocks(tmp_path, stale_after=60), RunLocks(tmp_path, stale_after=60)
    a.try_lock("r")
    age(a.path("r"), 120)
    judged = b.holder("r")
    assert b._why_stale("r", judged)
    assert c.try_lock("r")[0]
    assert b._break("r", judged) is False, "rule: a takeover breaks only the lock it judged stale"
    assert token_of(c, "r") == c.token, "rule: a takeover breaks only the lock it judged stale"
    assert not (tmp_path / LOCKS_DIR / "r.break").exists(), "rule: a breaker removes its .break file"


def test_a_lock_refreshed_after_it_was_judged_stale_is_not_broken(tmp_path):
    """B judged A's lock stale (no heartbeat); A's heartbeat comes back before B breaks it: A is alive."""
    a, b = RunLocks(tmp_path), RunLocks(tmp_path, stale_after=60)
    a.try_lock("r")
    age(a.path("r"), 120)
    judged = b.holder("r")
    assert b._why_stale("r", judged)
    a.heartbeat()
    assert b._break("r", judged) is False, "rule: a lock is broken only if it is still stale when broken"
    assert token_of(a, "r") == a.token, "rule: a lock is broken only if it is still stale when broken"


def test_a_dead_breaker_does_not_block_takeover_forever(tmp_path):
    a, b = RunLocks(tmp_path), RunLocks(tmp_path, stale_after=60)
    a.try_lock("r")
    age(a.path("r"), 120)
    breaker = tmp_path / LOCKS_DIR / "r.break"
    breaker.write_text("")
    assert b.try_lock("r") == (False, None), "rule: one breaker at a time (a live .break file blocks the others)"
    assert breaker.exists(), "rule: a fresh .break file is left to its breaker"
    age(breaker, BREAK_STALE_AFTER + 5)
    assert b.try_lock("r") == (False, None)  # this attempt clears the dead breaker's file ...
    assert not breaker.exists(), "rule: a .break file older than BREAK_STALE_AFTER is a dead breaker's, removed"
    taken, reason = b.try_lock("r")  # ... and the next takes the lock over
    assert taken and reason, "rule: after a dead breaker, a stale lock is taken over"


def test_a_lock_released_between_look_and_take_is_simply_taken(tmp_path):
    a, b = RunLocks(tmp_path), RunLocks(tmp_path)
    a.try_lock("r")
    judged = b.holder("r")
    a.release("r")
    assert b._break("r", judged) is True, "rule: a lock gone meanwhile needs no breaking"
    assert b.try_lock("r") == (True, None)


def test_heartbeat_refreshes_held_locks_only(tmp_path):
    a, b = RunLocks(tmp_path), RunLocks(tmp_path)
    a.try_lock("mine")
    b.try_lock("theirs")
    for rid in ("mine", "theirs"):
        age(a.path(rid), 100)
    a.heartbeat()
    assert time.time() - a.path("mine").stat().st_mtime < 10, "rule: a heartbeat refreshes the runner's locks"
    assert time.time() - a.path("theirs").stat().st_mtime > 90, "rule: a heartbeat touches no other runner's lock"


def test_the_lock_record_names_host_pid_and_token(tmp_path):
    a = RunLocks(tmp_path, runner="me")
    a.try_lock("r")
    record = json.loads(a.path("r").read_text())
    assert record["pid"] == os.getpid() and record["token"] == a.token and record["runner"] == "me"
    assert record["host"] == os.uname().nodename, "rule: a lock names its host (dead pids are judged there only)"


def test_an_own_lock_is_not_judged_by_pid(tmp_path):
    """This runner's own lock never looks dead to itself, nor does another host's (its pid means nothing here)."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    a = RunLocks(tmp_path, stale_after=60)
    a.try_lock("r")
    record = json.loads(a.path("r").read_text())
    assert a.stale_reason("r", {**record, "pid": dead.pid}) is None, "rule: a runner's own lock is not stale to it"
    assert a.stale_reason("r", {**record, "pid": dead.pid, "token": "x", "host": "elsewhere"}) is None, (
        "rule: a pid is judged only on its own host"
    )
    assert "not running" in a.stale_reason("r", {**record, "pid": dead.pid, "token": "x"})
    age(a.path("r"), 61)
    assert "no heartbeat" in a.stale_reason("r", record), "rule: any lock without a heartbeat is stale"


ZOMBIE_NAMES = ["python", "a) b) c"]  # /proc/<pid>/stat puts the name in parentheses: it may hold ')' itself


@pytest.mark.parametrize("name", ZOMBIE_NAMES)
def test_a_zombie_holder_counts_as_dead(name):
    child = subprocess.Popen([sys.executable, "-c", f"open('/proc/self/comm', 'w').write({name!r})"])
    stat = Path(f"/proc/{child.pid}/stat")
    deadline = time.time() + 30
    while stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z" and time.time() < deadline:
        time.sleep(0.02)
    try:
        assert pid_alive(os.getpid()), "rule: a running process is alive"
        assert not pid_alive(child.pid), "rule: a zombie (exited, not reaped) holds no lock"
    finally:
        child.wait()
    assert not pid_alive(child.pid), "rule: a reaped pid is dead"


# --- the runner under a takeover, and under --overwrite ---------------------------------------------


@pytest.fixture()
def two_runs(tmp_path):
    path = tmp_path / "locks.toml"
    path.write_text(TWO_RUNS)
    experiment = load_experiment(path)
    return experiment, list(experiment.sweep.unique_runs)


def other_runners_result(experiment, planned, real_run, tag: str):
    """The dataset another runner would write for ``planned``, marked ``written_by=tag``."""
    ds = real_run(planned.config)
    ds.attrs.update(sweep_attrs(experiment, planned))
    ds.attrs["written_by"] = tag
    return ds


def written_by(folder: Path, rid: str) -> str | None:
    return read_run(run_path(folder, rid)).attrs.get("written_by")


def test_a_run_taken_over_while_its_first_owner_computes_keeps_the_new_holders_result(tmp_path, two_runs, monkeypatch):
    """A's lock on run 0 goes stale mid-run (a stalled NFS client, a suspended process); B takes it over,
    computes, writes, releases. A's late result must not replace B's, and A must not count it as its own."""
    experiment, runs = two_runs
    folder = tmp_path / "out"
    real_run = simulate.run
    theirs = other_runners_result(experiment, runs[0], real_run, "B")
    b = RunLocks(folder, stale_after=1.0)

    def model(config, **kw):
        if config == runs[0].config:
            age(b.path(runs[0].run_id), 100)
            assert b.try_lock(runs[0].run_id)[0]
            write_run(theirs, run_path(folder, runs[0].run_id))
            b.release(runs[0].run_id)
        return real_run(config, **kw)

    monkeypatch.setattr(simulate, "run", model)
    result = run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True))
    assert written_by(folder, runs[0].run_id) == "B", (
        "rule: a runner writes a run's file only while it holds the run's lock (A lost it to B, which wrote)"
    )
    outcome = {o.run_id: o for o in result.outcomes}[runs[0].run_id]
    assert outcome.by_other and outcome.status == "completed", (
        "rule: a result the new holder wrote is recorded as another runner's"
    )
    assert written_by(folder, runs[1].run_id) is None, "rule: the runs A kept are A's own"


def test_a_runner_that_lost_its_lock_leaves_the_new_holder_alone(tmp_path, two_runs, monkeypatch):
    """As above, but B still computes when A finishes: A must neither release B's lock nor write the
    run (B will); once B's result is there, A takes it."""
    experiment, runs = two_runs
    folder = tmp_path / "out"
    real_run = simulate.run
    rid = runs[0].run_id
    theirs = other_runners_result(experiment, runs[0], real_run, "B")
    b = RunLocks(folder, stale_after=1.0)
    seen_at_a_finish = {}

    def b_finishes_later():
        time.sleep(3.0)
        seen_at_a_finish["lock"] = token_of(b, rid)
        seen_at_a_finish["file"] = run_path(folder, rid).exists()
        write_run(theirs, run_path(folder, rid))
        b.release(rid)

    later = threading.Thread(target=b_finishes_later)

    def model(config, **kw):
        if config == runs[0].config:
            age(b.path(rid), 100)
            assert b.try_lock(rid)[0]
            later.start()
        return real_run(config, **kw)

    monkeypatch.setattr(simulate, "run", model)
    try:
        result = run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True, poll=0.1))
    finally:
        if later.is_alive():
            later.join()
    assert seen_at_a_finish["lock"] == b.token, "rule: a runner releases only its own lock (B's survived A's release)"
    assert not seen_at_a_finish["file"], "rule: a runner writes a run's file only while it holds the run's lock"
    assert written_by(folder, rid) == "B", "rule: the new holder's result stands"
    assert {o.run_id: o for o in result.outcomes}[rid].by_other, "rule: A records B's result as another runner's"


def test_overwrite_recomputes_an_old_result_nobody_touched(tmp_path, two_runs, monkeypatch):
    experiment, runs = two_runs
    folder = tmp_path / "out"
    run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True))
    before = {r.run_id: run_path(folder, r.run_id).stat().st_ino for r in runs}
    real_run, calls = simulate.run, []
    monkeypatch.setattr(simulate, "run", lambda config, **kw: calls.append(config) or real_run(config, **kw))
    result = run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True, overwrite=True))
    assert len(calls) == 2, "rule: --overwrite recomputes every result that was there when the sweep started"
    assert all(run_path(folder, r.run_id).stat().st_ino != before[r.run_id] for r in runs), (
        "rule: --overwrite replaces the old files"
    )
    assert not any(o.by_other or o.skipped for o in result.outcomes), "rule: recomputed results are this runner's"


def test_under_overwrite_a_result_arriving_from_another_runner_is_kept(tmp_path, two_runs, monkeypatch):
    """While A runs with --overwrite, B (also overwriting, started a moment earlier) writes run 1.
    That result is newer than A's sweep: A keeps it and does not compute run 1 again."""
    experiment, runs = two_runs
    folder = tmp_path / "out"
    run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True))  # the old results
    real_run = simulate.run
    theirs = other_runners_result(experiment, runs[1], real_run, "B")
    calls = []

    def model(config, **kw):
        calls.append(config)
        if config == runs[0].config:  # A computes run 0; B meanwhile rewrites run 1
            b = RunLocks(folder)
            assert b.try_lock(runs[1].run_id)[0]
            write_run(theirs, run_path(folder, runs[1].run_id))
            b.release(runs[1].run_id)
        return real_run(config, **kw)

    monkeypatch.setattr(simulate, "run", model)
    result = run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True, overwrite=True))
    assert calls == [runs[0].config], "rule: under --overwrite a result written after the sweep started is kept"
    assert written_by(folder, runs[1].run_id) == "B", "rule: a newer result is not rewritten needlessly"
    outcomes = {o.run_id: o for o in result.outcomes}
    assert outcomes[runs[1].run_id].by_other and not outcomes[runs[0].run_id].by_other, (
        "rule: only the result that arrived is another runner's"
    )
    assert written_by(folder, runs[0].run_id) is None, "rule: --overwrite still replaces the result nobody rewrote"


def test_a_foreign_result_of_another_configuration_is_not_taken(tmp_path, two_runs, monkeypatch):
    """A file at a run's path whose configuration differs (a corrupted or hand-copied file) is not that run."""
    experiment, runs = two_runs
    folder = tmp_path / "out"
    real_run = simulate.run
    wrong = other_runners_result(experiment, runs[1], real_run, "B")  # run 1's configuration ...
    calls = []

    def model(config, **kw):
        calls.append(config)
        if config == runs[0].config:
            write_run(wrong, run_path(folder, runs[1].run_id))
        return real_run(config, **kw)

    wrong.attrs["config_json"] = runs[0].config.to_json()  # ... labelled as run 0's
    monkeypatch.setattr(simulate, "run", model)
    run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True))
    assert len(calls) == 2 and written_by(folder, runs[1].run_id) is None, (
        "rule: a result stands only for the configuration it records"
    )


def test_a_run_a_live_runner_holds_is_left_to_it_and_its_result_taken(tmp_path, two_runs, monkeypatch):
    experiment, runs = two_runs
    folder = tmp_path / "out"
    real_run = simulate.run
    theirs = other_runners_result(experiment, runs[1], real_run, "B")
    b = RunLocks(folder)
    assert b.try_lock(runs[1].run_id)[0]  # B holds run 1 from the start

    def b_finishes():
        time.sleep(1.0)
        write_run(theirs, run_path(folder, runs[1].run_id))
        b.release(runs[1].run_id)

    later = threading.Thread(target=b_finishes)
    calls = []

    def model(config, **kw):
        calls.append(config)
        if config == runs[0].config:
            later.start()
        return real_run(config, **kw)

    monkeypatch.setattr(simulate, "run", model)
    result = run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True, poll=0.1))
    later.join()
    assert calls == [runs[0].config], "rule: a run a live runner holds is not computed a second time"
    assert written_by(folder, runs[1].run_id) == "B" and {o.run_id: o for o in result.outcomes}[runs[1].run_id].by_other
    assert not any(e["event"] == "lock-taken-over" for e in read_log(folder)), "rule: a live lock is not taken over"


def test_a_run_released_without_a_result_is_computed_by_the_next_runner(tmp_path, two_runs, monkeypatch):
    experiment, runs = two_runs
    folder = tmp_path / "out"
    b = RunLocks(folder)
    assert b.try_lock(runs[1].run_id)[0]  # B holds run 1, then gives up without a result
    real_run, calls = simulate.run, []

    def model(config, **kw):
        calls.append(config)
        if config == runs[0].config:
            threading.Timer(0.5, b.release, args=(runs[1].run_id,)).start()
        return real_run(config, **kw)

    monkeypatch.setattr(simulate, "run", model)
    result = run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True, poll=0.1))
    assert calls == [runs[0].config, runs[1].config], "rule: a run released without a result is computed"
    assert all(o.status == "completed" and not o.by_other for o in result.outcomes)
    assert not list((folder / LOCKS_DIR).glob("*.lock")), "rule: a finished sweep leaves no lock of its own"


def test_a_stale_lock_on_a_missing_run_is_taken_over_and_logged(tmp_path, two_runs):
    experiment, runs = two_runs
    folder = tmp_path / "out"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock = folder / LOCKS_DIR / f"{runs[1].run_id}.lock"
    lock.parent.mkdir(parents=True)
    lock.write_text(json.dumps({"host": os.uname().nodename, "pid": dead.pid, "token": "dead"}))
    result = run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True))
    assert all(o.status == "completed" and not o.by_other for o in result.outcomes)
    taken = [e for e in read_log(folder) if e["event"] == "lock-taken-over"]
    assert [e["run_id"] for e in taken] == [runs[1].run_id] and f"pid {dead.pid}" in taken[0]["reason"], (
        "rule: a dead holder's lock is taken over, and the takeover logged with its reason"
    )
    assert not lock.exists(), "rule: the taker's lock is released at the end"


def test_an_interrupted_runner_logs_it_and_leaves_no_lock(tmp_path, two_runs, monkeypatch):
    experiment, runs = two_runs
    folder = tmp_path / "out"

    def model(config, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(simulate, "run", model)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(experiment, SweepOptions(out_dir=folder, mode="serial", quiet=True))
    assert [e["event"] for e in read_log(folder)][-1] == "sweep-interrupted", (
        "rule: an interrupted sweep says so in its log"
    )
    assert not list((folder / LOCKS_DIR).glob("*.lock")), "rule: an interrupted runner releases its locks"
