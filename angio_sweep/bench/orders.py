"""Second against fourth order in space: ``angio-sweep bench --orders``.

The tumour scene of the accuracy goals (mu = 10, M = 1, noise off, reflecting walls,
dt = 0.002) on each grid, once with ``stepper.space_order = 2`` and once with 4, in one
process (the machine's load moves absolute times; the ratio of the two, taken back to
back, is steadier): wall time of the whole run, time per step, CG iterations per step,
and the support's size.
"""

from __future__ import annotations

import json
import time

from ..api import resolve_scene
from ..simulation.simulate import run

GRIDS = (256, 384, 512)


def goal_config(
    n: int, t_end: float, order: int, dt: float = 0.002, mu: float = 10.0, in_time: int = 1, extra: dict | None = None
):
    """The accuracy goals' run: tumour, M = 1, noise off, on n x n at ``order`` (and ``in_time``: time_order;
    ``extra``: more stepper keys, e.g. the preconditioner)."""
    stepper = {"name": "semi-implicit", "space_order": order, **(extra or {})}
    if in_time != 1:
        stepper["time_order"] = in_time
    return resolve_scene(
        "tumour",
        grid={"shape": [n, n]},
        time={"t_end": t_end, "dt": dt},
        params={"mu": mu, "M": 1.0, "noise": 0.0},
        stepper=stepper,
        output={"field_interval": t_end, "cell_interval": t_end},
    )


def time_order(
    n: int, t_end: float, order: int, dt: float = 0.002, in_time: int = 1, mu: float = 10.0, extra: dict | None = None
) -> dict:
    """One timed run of the goal scene (after a two-step run that loads the compiled kernels)."""
    run(goal_config(n, 2 * dt, order, dt, mu, in_time, extra))
    t0, c0 = time.perf_counter(), time.process_time()
    ds = run(goal_config(n, t_end, order, dt, mu, in_time, extra))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    info = json.loads(ds.attrs["solver_info"])
    steps = int(ds.attrs["steps_taken"])
    return {
        "grid": n,
        "order": order,
        "time_order": in_time,
        "dt": dt,
        "status": ds.attrs["status"],
        "wall": wall,
        "cpu": cpu,  # the process's CPU time: on one thread, the run's wall time on a core of its own
        "steps": steps,
        "ms_per_step": 1e3 * wall / max(steps, 1),
        "cg_per_step": float(info.get("cg_iterations_mean", 0.0)),
        "cg_max": int(info.get("cg_iterations_max", 0)),
        "support": float(ds.n_support.values[-1]),
    }


def bench_orders(grids=GRIDS, t_end: float = 30.0, dt: float = 0.002) -> list[dict]:
    rows = []
    for n in grids:
        for order in (2, 4):
            rows.append(time_order(n, t_end, order, dt))
    return rows


def report(rows: list[dict], t_end: float) -> str:
    lines = [
        f"== tumour, mu = 10, M = 1, noise off, to t = {t_end:g}: space order 2 against 4, one process ==",
        f"  {'grid':>6} {'order':>5} {'whole run':>10} {'per step':>9} {'CG its/step (max)':>18} "
        f"{'support':>8}  status",
    ]
    by = {(r["grid"], r["order"]): r for r in rows}
    for r in rows:
        lines.append(
            f"  {r['grid']:>6} {r['order']:>5} {r['wall']:>9.1f}s {r['ms_per_step']:>7.3f}ms "
            f"{r['cg_per_step']:>11.1f} ({r['cg_max']:>3}) {r['support']:>8.0f}  {r['status']}"
        )
    for n in sorted({r["grid"] for r in rows}):
        if (n, 2) in by and (n, 4) in by:
            lines.append(
                f"  {n} x {n}: fourth order costs {by[n, 4]['wall'] / by[n, 2]['wall']:.2f}x the "
                f"second-order run ({by[n, 4]['cg_per_step'] / max(by[n, 2]['cg_per_step'], 1e-9):.2f}x "
                f"its CG iterations a step)"
            )
    return "\n".join(lines)


def bench_time_orders(n: int = 256, t_end: float = 30.0, dts=(0.002, 0.004)) -> list[dict]:
    """Fourth order in space with time_order 1 and 2 at each dt, back to back in one process."""
    return [time_order(n, t_end, 4, dt, in_time) for dt in dts for in_time in (1, 2)]


def report_time_orders(rows: list[dict], t_end: float) -> str:
    lines = [
        f"== tumour, mu = 10, M = 1, noise off, fourth order in space, to t = {t_end:g}: time_order 1 against 2 ==",
        f"  {'grid':>6} {'dt':>6} {'time order':>10} {'whole run':>10} {'per step':>9} {'CG its/step':>12}  status",
    ]
    for r in rows:
        lines.append(
            f"  {r['grid']:>6} {r['dt']:>6g} {r['time_order']:>10} {r['wall']:>9.1f}s {r['ms_per_step']:>7.3f}ms "
            f"{r['cg_per_step']:>12.1f}  {r['status']}"
        )
    first = {r["dt"]: r for r in rows if r["time_order"] == 1}
    for r in rows:
        if r["time_order"] == 2 and r["dt"] in first:
            lines.append(
                f"  dt = {r['dt']:g}: time_order 2 costs {r['wall'] / first[r['dt']]['wall']:.2f}x time_order 1"
            )
    return "\n".join(lines)
