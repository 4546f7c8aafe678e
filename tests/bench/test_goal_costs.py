"""``angio-sweep bench --goal-costs``: its candidates' syntax, and the JSON that ``goals --costs`` reads (a short
run on a small grid: what the file holds, not how fast)."""

from __future__ import annotations

import json

import pytest

from angio_sweep.analysis import goals
from angio_sweep.bench import goal_costs
from angio_sweep.bench.goal_costs import Candidate, parse_candidate


def test_a_candidate_is_read_from_its_keys_with_the_goals_defaults():
    assert parse_candidate("grid=384") == Candidate(384, order=4, dt=0.002, time_order=1)
    c = parse_candidate("grid=768, order=4, dt=0.001, time_order=2, preconditioner=jacobi, threads=2, guess=zero")
    assert (c.grid, c.dt, c.time_order, c.preconditioner, c.threads, c.guess) == (768, 0.001, 2, "jacobi", 2, "zero")


@pytest.mark.parametrize(
    "text, words",
    [
        ("order=4", "expected grid=N"),
        ("grid=256,order=3", "order 2 or 4"),
        ("grid=256,colour=red", "KEY=VALUE with KEY one of grid"),
        ("grid=256,preconditioner=ilu", "preconditioner must be one of auto, jacobi, multigrid"),
        ("grid=many", "invalid literal"),
    ],
)
def test_a_bad_candidate_is_refused_naming_it(text, words):
    with pytest.raises(ValueError, match=words) as err:
        parse_candidate(text)
    assert repr(text) in str(err.value)


def test_the_json_holds_the_baseline_and_each_candidate_in_the_format_goals_reads(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(goal_costs, "BASELINE", Candidate(16, order=2))
    path = tmp_path / "costs.json"
    assert (
        goal_costs.command(["grid=16,order=4,dt=0.01", "grid=16,order=4,dt=0.01,threads=1"], 10.0, 0.05, str(path)) == 0
    )
    data = json.loads(path.read_text())
    assert data["format"] == goals.COSTS_FORMAT and data["baseline"]["order"] == 2
    assert [r["threads"] for r in data["runs"]] == [None, 1]
    assert all(r["threads_used"] == 1 and r["cost_basis"] == "cpu" and r["cost"] == r["cpu"] for r in data["runs"])
    assert all(r["ratio_to_baseline"] > 0 and r["status"] == "completed" for r in data["runs"])
    costs = goals.read_costs(path)
    assert set(costs) == {goals.cost_key(10.0, 4, 1, "16x16", 0.01), goals.cost_key(10.0, 2, 1, "16x16", 0.002)}
    out = capsys.readouterr().out
    assert "16 x 16, order 4, dt 0.01, time_order 1: " in out and "x the baseline" in out
