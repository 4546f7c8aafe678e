"""The resolved run's cost: ``angio-sweep bench --resolved``.

Prints, in one process and from the same state:

- the 1000 x 1000 tumour scene (mu = 10, M = 1, noise off, dt = 0.002) over a window
  of steps from a realistic state (``--state`` a saved one, else the run is stepped
  from t = 0 to ``--state-t`` first), with the previous code path (Jacobi-CG, the
  support rebuilt every step) beside the current default (``preconditioner =
  "auto"``, the padded support): wall and CPU time per step, CG iterations per step,
  both EXTRAPOLATED to the whole run (15,000 steps) and labelled so; the change in f
  and in the cells between the two;
- (``--resolved-full``) the whole 1000 x 1000 run, measured, with 0.2.0's solver settings
  (``RELEASE_0_2``: the same multigrid CG at rtol 1e-8, started from the previous increments,
  H cut off at h_tol 1e-12)
  with 0.3.0's (``RELEASE_0_3``: H cut off at 1e-12, CG started from the linear extrapolation),
  with 0.4.0's (``RELEASE_0_4``: that start), and with the current default, and
  their ratios; with ``--resolved-threads 1 2`` the current default once on each thread count
  (``numba.set_num_threads``; the releases' settings on the last), each ratio against the first;
- the whole 512 x 512 and 256 x 256 runs (``simulate.run``, t = ``--t-end``) with
  both code paths.

The window is hand-stepped in the tracker's order (``bench.stepping``), so that a saved state
(``python -m angio_sweep.bench.stepping``) can be restarted. CPU time
(``time.process_time``, all threads) is printed beside wall time because this
machine is shared: compare ratios within one run of the bench.
"""

from __future__ import annotations

import contextlib
import json
import time

import numba
import numpy as np

from ..model import cells as cells_mod
from ..simulation.simulate import run
from .fine import fine_config
from .stepping import hand_stepped, load_state

PAPER_STEPS = 15_000
# the stepper defaults of earlier releases, with today's kernels and preconditioner
RELEASE_0_4 = {"cg_initial_guess": "extrapolated"}
RELEASE_0_3 = {**RELEASE_0_4, "h_tol": 1e-12}
# the baseline of the whole 1000 x 1000 run
RELEASE_0_2 = {**RELEASE_0_3, "cg_initial_guess": "previous", "cg_rtol": 1e-8}
# with the support rebuilt every step; the kernels are today's (the explicit increments added in the explicit pass)
PREVIOUS = {"preconditioner": "jacobi", **RELEASE_0_2}


@contextlib.contextmanager
def previous_support():
    """The support and its stencil rebuilt every step, as before the padded support."""
    saved = cells_mod.SUPPORT_MARGIN
    cells_mod.SUPPORT_MARGIN = 0.0
    try:
        yield
    finally:
        cells_mod.SUPPORT_MARGIN = saved


def _stepper(config, previous: bool, overrides: dict | None = None) -> dict:
    base = config.stepper.model_dump()
    return {**base, **(PREVIOUS if previous else {}), **(overrides or {})}


def _hand_stepper(config, state, previous: bool, threaded: bool):
    """Cells, solver, field step, f and H of ``config`` from ``state`` (``stepping.STATE_KEYS``, or None)."""
    st = _stepper(config, previous)
    config = config.model_copy(update={"stepper": config.stepper.model_copy(update=st)})  # h_tol reaches the cells
    run = hand_stepped(config, state, 0.0 if previous else None, threaded=threaded)
    return run.cells, run.solver, run.step, run.f3, run.h3


def _advance(cells, step, f3, h3, n: int) -> None:
    for _ in range(n):
        step(f3, h3, cells, 0.0)  # f^{n+1} from H^{n+1}, then the cells move (the tracker's order)
        cells.step(f3)
        cells.update_h(h3)


def _state_of(cells, f3) -> dict:
    return {"f": f3.copy(), "x": cells.x.copy(), "q": cells.q.copy(), "zeta": cells.zeta.copy(), "steps": cells.steps}


def realistic_state(n: int, t_state: float, path: str | None, threaded: bool, log=print) -> dict:
    """A state at t = t_state: loaded from ``path`` (``bench.stepping``'s format) or stepped from t = 0 with the default."""
    if path:
        return load_state(path)
    config = fine_config(n, 30.0)
    cells, _, step, f3, h3 = _hand_stepper(config, None, False, threaded)
    steps = int(round(t_state / config.time.dt))
    t0 = time.perf_counter()
    _advance(cells, step, f3, h3, steps)
    log(
        f"  (state: {steps} steps from t = 0 to t = {t_state:g} with the default path, "
        f"{time.perf_counter() - t0:.0f} s wall)"
    )
    return _state_of(cells, f3)


def window(n: int, state: dict, steps: int, previous: bool, threaded: bool) -> dict:
    """``steps`` steps from ``state``: time, CG iterations, and the end state."""
    config = fine_config(n, 30.0)
    cells, solver, step, f3, h3 = _hand_stepper(config, state, previous, threaded)
    _advance(cells, step, f3, h3, 1)  # compiles / loads the cached kernels: not timed (both paths take it)
    info = solver.info
    i0, s0 = info["cg_iterations_total"], info.get("cg_steps", 0)
    info["cg_iterations_max"] = 0
    b0 = cells.support_builds
    w0, c0 = time.perf_counter(), time.process_time()
    _advance(cells, step, f3, h3, steps)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {
        "path": "previous" if previous else "current",
        "steps": steps,
        "wall": wall,
        "cpu": cpu,
        "wall_per_step": wall / steps,
        "cpu_per_step": cpu / steps,
        "cg_mean": (info["cg_iterations_total"] - i0) / max(info.get("cg_steps", 0) - s0, 1),
        "cg_max": info["cg_iterations_max"],
        "support": cells.n_support,
        "support_builds": cells.support_builds - b0,
        "solver_info": {k: v for k, v in info.items() if isinstance(v, (int, float, str, bool))},
        "end": _state_of(cells, f3),
    }


@contextlib.contextmanager
def numba_threads(n: int | None):
    """numba's thread count set to ``n`` (at most NUMBA_NUM_THREADS) for the block; None leaves it."""
    saved = numba.get_num_threads()
    if n is not None:
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        numba.set_num_threads(saved)


def full_run(
    n: int,
    t_end: float,
    previous: bool,
    overrides: dict | None = None,
    label: str | None = None,
    threads: int | None = None,
) -> dict:
    """The whole run through ``simulate.run`` (py-pde's Controller), its wall time and iterations.

    ``previous``: the previous code path (``PREVIOUS``, the support rebuilt every step); ``overrides``:
    stepper settings on top (e.g. ``RELEASE_0_2``), with ``label`` naming the row; ``threads``:
    numba's thread count for the run (None: as it is)."""
    config = fine_config(n, t_end)
    stepper = _stepper(config, previous, overrides)
    config = config.model_copy(update={"stepper": config.stepper.model_copy(update=stepper)})
    ctx = previous_support() if previous else contextlib.nullcontext()
    with ctx, numba_threads(threads):
        run(fine_config(16, 0.004))  # loads the cached kernels
        c0 = time.process_time()
        ds = run(config)
        cpu = time.process_time() - c0
        used_threads = numba.get_num_threads()
    info = json.loads(ds.attrs["solver_info"])
    return {
        "path": label or ("previous" if previous else "current"),
        "grid": n,
        "t_end": t_end,
        "status": ds.attrs["status"],
        "cg_rtol": stepper["cg_rtol"],
        "initial_guess": stepper["cg_initial_guess"],
        "h_tol": stepper["h_tol"],
        "wall": float(ds.attrs["wall_time"]),
        "cpu": cpu,
        "compute": float(ds.attrs["solver_time"]) + float(ds.attrs["tracker_time"]),
        "steps": int(ds.attrs["steps_taken"]),
        "cg_mean": info.get("cg_iterations_mean"),
        "cg_max": info.get("cg_iterations_max"),
        "preconditioner": info.get("preconditioner"),
        "mg_steps": info.get("mg_steps", 0),
        "threads": used_threads,
        "cg_threads": info.get("cg_threads"),
        "f_end": ds.f.isel(time=-1).values,
    }


def _line(r: dict, extrapolate: bool) -> str:
    text = (
        f"    {r['path']:8s}: {r['cpu_per_step'] * 1e3:7.1f} ms CPU/step, {r['wall_per_step'] * 1e3:7.1f} ms "
        f"wall/step; CG {r['cg_mean']:.1f} its/step (max {r['cg_max']}); support {r['support']}, "
        f"{r['support_builds']} support builds"
    )
    if extrapolate:
        text += (
            f"\n              -> whole run EXTRAPOLATED ({PAPER_STEPS} steps): "
            f"{r['wall_per_step'] * PAPER_STEPS / 60:.1f} min wall, {r['cpu_per_step'] * PAPER_STEPS / 60:.1f} min CPU"
        )
    return text


def report_window(n: int, t_state: float, prev: dict, cur: dict) -> str:
    lines = [
        f"== resolved run: tumour, {n} x {n}, mu = 10, M = 1, noise off; {cur['steps']} steps from "
        f"t = {t_state:g} (same state, same process) =="
    ]
    lines += [_line(prev, True), _line(cur, True)]
    df = np.abs(prev["end"]["f"] - cur["end"]["f"]).max()
    dx = np.abs(prev["end"]["x"] - cur["end"]["x"]).max()
    lines.append(
        f"    current / previous: CPU x{prev['cpu'] / cur['cpu']:.2f} faster, wall x{prev['wall'] / cur['wall']:.2f}; "
        f"max |df| {df:.1e}, max |dx_cell| {dx:.1e}; current preconditioner "
        f"{cur['solver_info'].get('preconditioner')} (multigrid on {cur['solver_info'].get('mg_steps', 0)} "
        f"of the steps), goals: <= 3 min wall, <= 20 CG its/step"
    )
    return "\n".join(lines)


def _thread_label(threads: int | None) -> str:
    return "current" if threads is None else f"current, {threads} thread{'' if threads == 1 else 's'}"


def _ratio(value: float, base: float) -> str:
    """'1.30x less' or '1.51x more': value beside base."""
    return f"{base / value:.2f}x less" if value <= base else f"{value / base:.2f}x more"


def report_full(rows: list, pairs: list) -> str:
    """Whole runs (``rows``), then each (base, row) index pair of ``pairs`` as a ratio."""
    n, t, steps = rows[0]["grid"], rows[0]["t_end"], rows[0]["steps"]
    lines = [f"== whole run: tumour, {n} x {n}, t = {t:g} ({steps} steps), simulate.run =="]
    for r in rows:
        lines.append(
            f"    {r['path']:8s}: wall {r['wall']:.1f} s, CPU {r['cpu']:.1f} s (solver + tracker, py-pde's "
            f"profiler, all threads: {r['compute']:.1f} s) "
            f"[{r['status']}], numba threads {r['threads']}, "
            f"CG {r['cg_mean']:.1f} its/step (max {r['cg_max']}), {r['preconditioner']}, "
            f"multigrid on {r['mg_steps']} steps, rtol {r['cg_rtol']:g}, {r['initial_guess']} guess, "
            f"h_tol {r['h_tol']:g}"
        )
    for b, k in pairs:
        base, r = rows[b], rows[k]
        lines.append(
            f"    {r['path']} against {base['path']}: wall {_ratio(r['wall'], base['wall'])}, "
            f"CPU {_ratio(r['cpu'], base['cpu'])}; max |df| at t = {t:g}: "
            f"{np.abs(base['f_end'] - r['f_end']).max():.1e}"
        )
    lines.append("    goals: <= 3 min (180 s) wall, <= 20 CG its/step")
    return "\n".join(lines)


def command(args) -> int:
    log = print
    n = 1000
    out = {}
    if args.resolved_steps > 0:
        state = realistic_state(n, args.state_t, args.state, not args.serial, log)
        t_state = float(state["steps"]) * 0.002
        prev = window(n, state, args.resolved_steps, True, not args.serial)
        cur = window(n, state, args.resolved_steps, False, not args.serial)
        print(report_window(n, t_state, prev, cur), flush=True)
        out["window"] = {
            k: {kk: vv for kk, vv in r.items() if kk != "end"} for k, r in (("previous", prev), ("current", cur))
        }
    if args.resolved_full:
        threads = args.resolved_threads or [None]
        releases = [(RELEASE_0_2, "0.2.0"), (RELEASE_0_3, "0.3.0"), (RELEASE_0_4, "0.4.0")]
        rows = [full_run(n, 30.0, False, settings, label, threads[-1]) for settings, label in releases]
        first = len(rows)
        rows += [full_run(n, 30.0, False, None, _thread_label(th), th) for th in threads]
        last = len(rows) - 1  # the current default on the releases' thread count
        pairs = [(k, last) for k in range(first)] + [(first, k) for k in range(first + 1, len(rows))]
        print(report_full(rows, pairs), flush=True)
        out["full_1000"] = {r["path"]: {k: v for k, v in r.items() if k != "f_end"} for r in rows}
    for g in (g for g in args.grids if g > 0):  # --grids 0: the window only
        prev = full_run(g, args.t_end, True)
        cur = full_run(g, args.t_end, False)
        print(report_full([prev, cur], [(0, 1)]), flush=True)
        out[f"full_{g}"] = {r["path"]: {k: v for k, v in r.items() if k != "f_end"} for r in (prev, cur)}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2, default=float)
    return 0
