"""The cost goals' own benchmark: ``angio-sweep bench --goal-costs``.

Times exactly the runs whose cost a goal judges (the tumour scene of the goals: M = 1,
noise off, reflecting walls, at ``--mu``, to ``--t-end``), one after the other in one
process, each after a two-step run that loads the compiled kernels: the second-order
256 x 256 run at dt = 0.002 first, as the in-run baseline, then each ``--candidate``,
with its wall time and its ratio to the baseline. ``--json`` writes the file that
``angio-sweep goals --costs FILE`` reads (``analysis.goals.read_costs``), so the cost
verdicts come from runs timed for the purpose rather than from a study's wall times.

A candidate is ``grid=N,order=2|4,dt=DT,time_order=1|2`` with, optionally,
``preconditioner=auto|jacobi|multigrid``, ``threads=N`` (numba's threads for that run)
and ``guess=zero|previous|extrapolated|three-step`` (CG's initial guess): the solve's
levers, which change the cost and, within the CG tolerance, not the answer.

A candidate runs on one numba thread unless it says ``threads=N``. Each row holds the wall
time and the process's CPU time; the **cost** is the CPU time of a one-thread run (its wall
time on a core of its own, which other jobs sharing the cores do not inflate) and the wall
time of a run on more threads (only as good as the cores were free).
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import sys
from dataclasses import asdict, dataclass

from .. import __version__
from ..analysis.goal_costs import COSTS_FORMAT
from .orders import time_order
from .resolved import numba_threads

LEVERS = {
    "preconditioner": ("auto", "jacobi", "multigrid"),
    "guess": ("zero", "previous", "extrapolated", "three-step"),
}


@dataclass(frozen=True)
class Candidate:
    """One run whose cost a goal judges, and the solve's levers it runs with (None: the stepper's default)."""

    grid: int
    order: int = 4
    dt: float = 0.002
    time_order: int = 1
    preconditioner: str | None = None
    threads: int | None = None
    guess: str | None = None

    def stepper_extra(self) -> dict:
        extra = {}
        if self.preconditioner is not None:
            extra["preconditioner"] = self.preconditioner
        if self.guess is not None:
            extra["cg_initial_guess"] = self.guess
        return extra

    def text(self) -> str:
        words = f"{self.grid} x {self.grid}, order {self.order}, dt {self.dt:g}, time_order {self.time_order}"
        for name in ("preconditioner", "threads", "guess"):
            if getattr(self, name) is not None:
                words += f", {name} {getattr(self, name)}"
        return words


BASELINE = Candidate(256, order=2)
DEFAULT_CANDIDATES = (Candidate(256), Candidate(384), Candidate(512))


def parse_candidate(text: str) -> Candidate:
    """``grid=N,order=4,dt=0.002,time_order=1[,preconditioner=P,threads=N,guess=G]`` as a Candidate."""
    fields: dict = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or key not in Candidate.__dataclass_fields__:
            names = ", ".join(Candidate.__dataclass_fields__)
            raise ValueError(f"candidate {text!r}: {part!r} is not KEY=VALUE with KEY one of {names}")
        fields[key] = value.strip()
    if "grid" not in fields:
        raise ValueError(f"candidate {text!r}: expected grid=N (and optionally order, dt, time_order, ...)")
    try:
        out = Candidate(
            grid=int(fields["grid"]),
            order=int(fields.get("order", 4)),
            dt=float(fields.get("dt", 0.002)),
            time_order=int(fields.get("time_order", 1)),
            preconditioner=fields.get("preconditioner"),
            threads=int(fields["threads"]) if "threads" in fields else None,
            guess=fields.get("guess"),
        )
    except ValueError as err:
        raise ValueError(f"candidate {text!r}: {err}") from None
    if out.order not in (2, 4) or out.time_order not in (1, 2) or out.grid < 8 or out.dt <= 0:
        raise ValueError(f"candidate {text!r}: expected grid >= 8, order 2 or 4, dt > 0, time_order 1 or 2")
    for name, allowed in LEVERS.items():
        if getattr(out, name) not in (None, *allowed):
            raise ValueError(f"candidate {text!r}: {name} must be one of {', '.join(allowed)}")
    if out.threads is not None and out.threads < 1:
        raise ValueError(f"candidate {text!r}: threads must be >= 1")
    return out


def time_candidate(c: Candidate, mu: float, t_end: float) -> dict:
    """One timed run of ``c`` (warm kernels), with the candidate's settings beside the figures."""
    with numba_threads(c.threads or 1):
        row = time_order(c.grid, t_end, c.order, c.dt, in_time=c.time_order, mu=mu, extra=c.stepper_extra())
        threads = _numba_threads()
    row.update(asdict(c), mu=mu, t_end=t_end, threads_used=threads)
    row["cost"] = row["cpu"] if threads == 1 else row["wall"]
    row["cost_basis"] = "cpu" if threads == 1 else "wall"
    return row


def _numba_threads() -> int:
    import numba  # deferred, start-up: loads numba

    return numba.get_num_threads()


def bench_goal_costs(candidates, mu: float = 10.0, t_end: float = 30.0) -> dict:
    """The baseline, then each candidate, timed back to back in this process; the JSON ``--costs`` reads."""
    base = time_candidate(BASELINE, mu, t_end)
    runs = []
    for c in candidates:
        row = time_candidate(c, mu, t_end)
        row["ratio_to_baseline"] = row["cost"] / base["cost"]
        runs.append(row)
    return {
        "format": COSTS_FORMAT,
        "command": "angio-sweep bench --goal-costs",
        "measured": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "version": __version__,
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "niceness": os.nice(0),
        "mu": mu,
        "t_end": t_end,
        "baseline": base,
        "runs": runs,
    }


def report(result: dict) -> str:
    base = result["baseline"]
    lines = [
        f"== the cost goals' runs: tumour, mu = {result['mu']:g}, M = 1, noise off, to t = {result['t_end']:g}; "
        f"one process, kernels warm, niceness {result['niceness']} ==",
        f"  baseline {BASELINE.text()}: {_cost_text(base)} ({base['ms_per_step']:.2f} ms a step, "
        f"{base['cg_per_step']:.1f} CG iterations a step, {base['threads_used']} thread(s))",
    ]
    for r in result["runs"]:
        c = Candidate(**{k: r[k] for k in Candidate.__dataclass_fields__})
        lines.append(
            f"  {c.text()}: {_cost_text(r)} = {r['ratio_to_baseline']:.2f}x the baseline "
            f"({r['ms_per_step']:.2f} ms a step, {r['cg_per_step']:.1f} CG its a step, {r['threads_used']} thread(s)), "
            f"{r['status']}"
        )
    return "\n".join(lines)


def _cost_text(row: dict) -> str:
    if row["cost_basis"] == "cpu":
        return f"{row['cost']:.1f} s of CPU on one thread (wall {row['wall']:.1f} s)"
    return f"{row['cost']:.1f} s wall on {row['threads_used']} threads (CPU {row['cpu']:.1f} s)"


def command(candidates: list[str] | None, mu: float, t_end: float, json_path: str | None) -> int:
    try:
        chosen = [parse_candidate(c) for c in candidates] if candidates else list(DEFAULT_CANDIDATES)
    except ValueError as err:
        print(f"error: --candidate {err}", file=sys.stderr)
        return 2
    result = bench_goal_costs(chosen, mu, t_end)
    print(report(result), flush=True)
    if json_path:
        tmp = f"{json_path}.tmp{os.getpid()}"
        with open(tmp, "w") as fh:
            json.dump(result, fh, indent=2)
        os.replace(tmp, json_path)
    return 0
