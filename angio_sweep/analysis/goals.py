"""The accuracy and cost goals of the tumour scene, judged from work-precision tables.

The goals (tumour scene, M = 1, explicit cells, noise off, reflecting walls, against
a resolved reference, at t = 10 and t = 30; each run's cost is its compute time to
its end):

- mu = 10: f max <= 5e-3, f RMS where degraded <= 1e-3, vessel area within 2 %,
  cells <= 0.02 RMS, the run in <= 15 s;
- mu = 100: vessel area within 2 %, f RMS where degraded <= 1e-2, cells <= 0.05,
  the run in <= 30 s.

A table is either a **space** table (its runs on grids coarser than the reference's,
at the reference's dt: their difference is the spatial error) or a **time** table
(its runs on the reference's own grid at larger dts: the time error alone). A run's
error is the space table's difference plus the reference's own error where the study
measured it (``workprecision.reference_error``); when a time table of the same case
holds a run of the same stepper at the same dt, its time error (and that reference's
own error) is added, measured on the time table's grid. A goal is met by a run when
that sum is within the bound and the run's cost (its compute time to t = 30; a study
that ends earlier has its cost scaled by 30 / its end) within the cost goal ("missed in
cost" when only runs over the cost goal meet the bound); a goal whose
reference's own error exceeds a third of the bound is marked as not checkable.

A study's compute times are taken with whatever else shares the cores. A **costs file**
(``read_costs``: the JSON of ``angio-sweep bench --goal-costs``, the runs timed one after
the other in one process) replaces them: each run of a table whose case (mu), space order,
time order, grid and dt the file timed gets the file's wall time, and the text says where
each cost came from.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from .errors import measure_text
from .goal_costs import COST_TIME, cost_key
from .goal_costs import COSTS_FORMAT as COSTS_FORMAT  # re-exported with read_costs: what goals --costs reads
from .goal_costs import read_costs as read_costs
from .workprecision import TABLE_NAME, read_table, reference_error, reference_space_error, rows_where, value_at

TIMES = (10.0, 30.0)
OWN_ERROR_SHARE = 1.0 / 3.0  # a reference checks a bound when its own error is at most this share of it
STUDY_COST = "study compute time"


@dataclass(frozen=True)
class Case:
    """One parameter set's goals: the bound on each error measure, and on the run's cost (s)."""

    name: str
    mu: float
    bounds: dict
    cost: float


CASES = (
    Case("mu = 10", 10.0, {"field_max": 5e-3, "field_l2_degraded": 1e-3, "vessel_area": 0.02, "cells_rms": 0.02}, 15.0),
    Case("mu = 100", 100.0, {"vessel_area": 0.02, "field_l2_degraded": 1e-2, "cells_rms": 0.05}, 30.0),
)


@dataclass
class RunError:
    """One run's error at one measure and time, in parts."""

    label: str
    key: tuple  # (stepper, grid, dt): what identifies the run across tables
    space: float
    space_own: float
    time: float = np.nan  # from a time table, when one measured this stepper and dt
    time_own: float = 0.0
    cost: float = np.nan
    cost_source: str = STUDY_COST
    composite: bool = False  # no study ran it: its space error at the reference's dt plus another dt's time error

    @property
    def total(self) -> float:
        parts = [self.space, self.space_own]
        if np.isfinite(self.time):
            parts += [self.time, self.time_own]
        return float(sum(parts))


@dataclass
class Verdict:
    """One goal (case, time, measure): met or missed, with the run that decides it."""

    case: str
    time: float
    measure: str
    bound: float
    cost_bound: float
    status: str  # "met", "missed", "missed in cost" (only runs over the cost goal meet the bound) or "not checkable"
    best: RunError | None = None  # the cheapest run meeting the bound, else the run nearest to it
    own: float = 0.0
    runs: list = field(default_factory=list)
    threshold: float = 0.5  # the vessel's threshold on f, for the text


def _stepper_key(text: str) -> str:
    """The stepper's JSON with time_order filled in (tables written before it existed lack it)."""
    stepper = json.loads(text)
    if stepper.get("name") == "semi-implicit":
        stepper.setdefault("time_order", 1)
    stepper.pop("preconditioner", None)  # a solve setting: the same answer within the CG tolerance
    return json.dumps(stepper, sort_keys=True)


def _run_cost_key(mu: float, run: RunError) -> tuple:
    stepper = json.loads(run.key[0])
    return cost_key(mu, stepper.get("space_order", 2), stepper.get("time_order", 1), run.key[1], run.key[2])


def apply_costs(verdicts: list[Verdict], costs: dict, cases=None) -> None:
    """Each run's cost from ``costs`` (``read_costs``) where it timed that run; the verdicts judged again."""
    by_name = {c.name: c for c in (cases or CASES)}
    for v in verdicts:
        case = by_name[v.case]
        for run in v.runs:
            found = costs.get(_run_cost_key(case.mu, run))
            if found is not None:
                run.cost, run.cost_source = found
            elif run.cost_source == STUDY_COST:
                run.cost_source = f"{STUDY_COST}, not benchmarked"
        _decide(v)


def case_of(table: xr.Dataset) -> Case | None:
    """The case whose parameters the table's study ran (M = 1, noise off, mu of the case), else None."""
    params = json.loads(table.attrs.get("params_json", "{}"))
    if table.attrs.get("scene") != "tumour" or params.get("M") != 1.0 or params.get("noise", 0.0) != 0.0:
        return None
    return next((c for c in CASES if params.get("mu") == c.mu), None)


def is_time_table(table: xr.Dataset) -> bool:
    """Whether every method run is on the reference's own grid (so its errors are time errors)."""
    methods = rows_where(table, role="method")
    return bool(methods.size) and bool(np.all(table["points"].values[methods] == table.attrs["reference_points"]))


def _own(table, measure, t) -> float:
    """The reference's own error that a table's differences leave out.

    A space table's runs share its reference's dt, so they share its time error, which
    the time tables measure on their own: only the reference's spatial error is left
    out (counting its dt check too would count the time error twice). A time table's
    runs share its grid: its own error is the reference's (its dt check).
    """
    if is_time_table(table):
        own, _ = reference_error(table, measure, t)
    else:
        own = reference_space_error(table, measure, t)
    return abs(own) if np.isfinite(own) else 0.0


ORDER_WORDS = {2: "second order", 4: "fourth order"}
SPACE_ROLES = ("grid-reference", "reference-grid-check")  # the reference's stepper on a coarser grid at its dt


def _rows(table) -> np.ndarray:
    """The method rows, then the reference stepper's runs on coarser grids at its dt that no method row repeats.

    The latter (the grid check, and each method grid's same-grid reference) differ from the
    reference by their spatial error alone, like a space table's method runs.
    """
    methods = rows_where(table, role="method")
    seen = {_row_key(table, r) for r in methods}
    extra = []
    if not is_time_table(table):
        for r in np.concatenate([rows_where(table, role=role) for role in SPACE_ROLES]):
            if _row_key(table, r) not in seen:
                seen.add(_row_key(table, r))
                extra.append(r)
    rows = np.concatenate([methods, np.asarray(extra, dtype=methods.dtype)])
    return rows[table["status"].values[rows] == "completed"]


def _row_key(table, r) -> tuple:
    return (
        _stepper_key(str(table["stepper_json"].values[r])),
        str(table["grid"].values[r]),
        float(table["dt"].values[r]),
    )


def _row_label(table, r, key) -> str:
    method = str(table["method"].values[r])
    if str(table["role"].values[r]) != "method":
        method = ORDER_WORDS.get(json.loads(key[0]).get("space_order", 2), method)
    return f"{method}, {key[1]}, dt {key[2]:g}"


def _runs(table, measure, t) -> list[RunError]:
    """The runs of a table (``_rows``) with their errors at ``measure`` and ``t`` (completed runs only)."""
    rows = _rows(table)
    err = np.abs(value_at(table, measure, rows, t))
    last = float(table["time"].values[-1])
    # the cost goal is for the run to COST_TIME: a shorter study's cost is scaled (the step's cost is steady)
    cost = value_at(table, "compute_time", rows, last) * max(COST_TIME / last, 1.0)
    own = _own(table, measure, t)
    out = []
    for r, e, c in zip(rows, err, cost):
        key = _row_key(table, r)
        label = _row_label(table, r, key)
        out.append(RunError(label, key, float(e), own, cost=float(c)))
    return out


def _time_errors(tables, measure, t) -> dict:
    """(stepper, dt) -> (time error, that reference's own error), from the time tables."""
    out = {}
    for table in tables:
        for run in _runs(table, measure, t):
            stepper, _, dt = run.key
            out.setdefault((stepper, dt), (run.space, run.space_own))
    return out


def judge(case: Case, tables: list[xr.Dataset], t: float, measure: str) -> Verdict:
    """One goal from the case's tables (space and time ones)."""
    bound = case.bounds[measure]
    space = [tb for tb in tables if not is_time_table(tb) and _has_time(tb, t)]
    times = _time_errors([tb for tb in tables if is_time_table(tb) and _has_time(tb, t)], measure, t)
    runs = []
    for table in space:
        for run in _runs(table, measure, t):
            run.time, run.time_own = times.get((run.key[0], run.key[2]), (np.nan, 0.0))
            runs.append(run)
    ran = {r.key for r in runs}
    runs += [c for r in list(runs) for c in _composites(r, times) if c.key not in ran]
    own = max((r.space_own for r in runs), default=0.0)
    threshold = float(tables[0].attrs.get("vessel_threshold", 0.5)) if tables else 0.5
    verdict = Verdict(case.name, t, measure, bound, case.cost, "missed", own=own, runs=runs, threshold=threshold)
    return _decide(verdict)


def _without_time_order(stepper: str) -> str:
    return json.dumps({k: v for k, v in json.loads(stepper).items() if k != "time_order"}, sort_keys=True)


def _composites(run: RunError, times: dict) -> list[RunError]:
    """``run``'s grid at each other time order and dt that a time table measured with its space order.

    Its error is the run's spatial error plus that time error (the two parts of the additive
    model the goals use anyway); no study ran it, so it counts only once a costs file timed it.
    """
    out = []
    for (stepper, dt), (err, own) in times.items():
        if _without_time_order(stepper) != _without_time_order(run.key[0]) or (stepper, dt) == run.key[::2]:
            continue
        order = json.loads(stepper).get("time_order", 1)
        label = f"{run.label.split(',')[0]}, {run.key[1]}, dt {dt:g}, time_order {order}"
        out.append(
            RunError(
                label,
                (stepper, run.key[1], dt),
                run.space,
                run.space_own,
                err,
                own,
                cost_source="not timed",
                composite=True,
            )
        )
    return out


def _decide(verdict: Verdict) -> Verdict:
    """The verdict's status and deciding run, from its runs' errors and costs (a composite only once timed)."""
    runs = [r for r in verdict.runs if not r.composite or np.isfinite(r.cost)]
    bound = verdict.bound
    if not runs:
        verdict.status = "not measured"
        return verdict
    accurate = [r for r in runs if r.total <= bound]
    if accurate:
        verdict.best = min(accurate, key=lambda r: r.cost)
        verdict.status = "met" if verdict.best.cost <= verdict.cost_bound else "missed in cost"
    else:
        verdict.best = min(runs, key=lambda r: r.total)
        verdict.status = "missed"
    if verdict.own > OWN_ERROR_SHARE * bound and verdict.status != "met":
        verdict.status = "not checkable"
    return verdict


def _has_time(table, t) -> bool:
    return bool(np.any(np.isclose(table["time"].values, t)))


def judge_all(tables: list[xr.Dataset]) -> list[Verdict]:
    """Every goal of every case that the tables measure, at TIMES."""
    verdicts = []
    for case in CASES:
        mine = [tb for tb in tables if case_of(tb) is case]
        if not mine:
            continue
        for t in TIMES:
            for measure in case.bounds:
                verdicts.append(judge(case, mine, t, measure))
    return verdicts


def read_folders(folders) -> tuple[list[xr.Dataset], list[str]]:
    """The work-precision tables of study folders (``analysis/workprecision.nc``), and a note per folder skipped."""
    tables, skipped = [], []
    for folder in folders:
        path = Path(folder) / "analysis" / TABLE_NAME
        if not path.is_file():
            skipped.append(f"{folder}: no table at {path} (run its study first)")
            continue
        table = read_table(path)
        if case_of(table) is None:
            skipped.append(f"{folder}: not a study of a goal's case (tumour, M = 1, noise off, mu = 10 or 100)")
            continue
        tables.append(table)
    return tables, skipped


def _parts_text(run: RunError) -> str:
    text = f"{run.total:.2g} = space {run.space:.2g} + its reference's own {run.space_own:.2g}"
    if np.isfinite(run.time):
        text += f" + time {run.time:.2g} + its reference's own {run.time_own:.2g}"
    else:
        text += " (time error not measured)"
    return text


def verdict_lines(verdicts: list[Verdict], every_run: bool = False) -> list[str]:
    """The verdicts as text, a goal a line (and the run deciding it on the next; ``every_run``: then each
    run judged, cheapest first, once per label)."""
    lines = []
    for v in verdicts:
        words = measure_text(v.measure, v.threshold)
        head = f"{v.case}, t = {v.time:g}, {words} <= {v.bound:g} in <= {v.cost_bound:g} s: {v.status.upper()}"
        lines.append(head)
        if v.best is None:
            continue
        run = v.best
        which = "cheapest meeting the bound" if v.status in ("met", "missed in cost") else "nearest"
        ratio = f" ({run.total / v.bound:.2g} x the bound)" if v.bound > 0 else ""
        lines.append(f"    {which}: {run.label}: {_parts_text(run)}{ratio}, {run.cost:.3g} s ({run.cost_source})")
        if every_run:
            judged = {r.label: r for r in reversed(v.runs) if not r.composite or np.isfinite(r.cost)}
            for r in sorted(judged.values(), key=lambda r: r.cost if np.isfinite(r.cost) else np.inf):
                lines.append(f"      run: {r.label}: {_parts_text(r)} ({r.total / v.bound:.2g} x), {r.cost:.3g} s")
    return lines


def all_goals_run(verdicts: list[Verdict], case: str) -> str | None:
    """The cheapest run that meets every goal of ``case`` at every time measured, or None."""
    mine = [v for v in verdicts if v.case == case]
    if not mine or any(not v.runs for v in mine):
        return None
    by_key = {}
    for v in mine:
        for r in v.runs:
            by_key.setdefault(r.label, []).append(r.total <= v.bound and r.cost <= v.cost_bound)
    winners = [label for label, ok in by_key.items() if len(ok) == len(mine) and all(ok)]
    if not winners:
        return None
    cost = {r.label: r.cost for v in mine for r in v.runs}
    return min(winners, key=lambda label: cost[label] if math.isfinite(cost[label]) else math.inf)
