"""The fine-grid benchmark (``python -m angio_sweep.bench.studies --fine``): the tumour scene on 1000 x 1000
(dx = 0.05 = a5 / 2) to t = 30 with this project's stepper, its time and what made it feasible (the support of
H, the implicit region, CG iterations), and how much it differs from the 512 x 512 run at the same dt."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

FINE_DIR = Path("results") / "bench-fine"


def fine_config(n: int, t_end: float, dt: float = 0.002):
    # deferred, start-up: `angio-sweep bench --help` loads no pydantic
    from ..api import resolve_scene

    return resolve_scene(
        "tumour",
        grid={"shape": [n, n]},
        time={"t_end": t_end, "dt": dt},
        params={"noise": 0.0, "mu": 10.0, "M": 1.0},
        output={"field_interval": min(t_end, 1.0), "cell_interval": min(t_end, 0.1)},
    )


def _run_saved(config, out_dir: Path, log):
    """A run of ``config`` in ``out_dir``/tumour-<n>, through the sweep runner: read back if complete, else
    computed (a folder per grid: a results folder holds one sweep)."""
    # deferred, start-up: `angio-sweep bench --help` loads no pydantic
    from ..api import run_configs

    n = config.grid.shape[0]
    folder = out_dir / f"tumour-{n}"
    log(f"  (tumour {n} x {n} to t = {config.time.t_end:g} in {folder})")
    return run_configs([config], folder, name=f"bench-fine-{n}")[0]


def fine_run(
    n: int = 1000,
    t_end: float = 30.0,
    compare_n: int = 512,
    out_dir: Path = FINE_DIR,
    log=print,
    threshold: float = 0.9,
) -> dict:
    """The full scene on n x n with this project's default stepper: time, and what made it feasible."""
    # deferred, start-up: `angio-sweep bench --help` loads no xarray and scipy
    from ..analysis.errors import run_errors

    # deferred, start-up: `angio-sweep bench --help` loads no pydantic
    from ..config.steppers import DEFAULT_H_TOL

    # deferred, start-up: `angio-sweep bench --help` loads no numba and scipy
    from ..model.cells import h_cutoff_radius

    t0 = time.perf_counter()
    ds = _run_saved(fine_config(n, t_end), out_dir, log)
    wall = time.perf_counter() - t0
    a = ds.attrs
    info = json.loads(a["solver_info"]) if isinstance(a.get("solver_info"), str) else {}
    steps = int(a["steps_taken"])
    support = ds["n_support"].values
    out = {
        "grid": n,
        "t_end": t_end,
        "status": a["status"],
        "failure": a["failure_reason"],
        "wall_time": float(a["wall_time"]),
        "this_call": wall,
        "steps": steps,
        "compute": float(a["solver_time"]) + float(a["tracker_time"]),
        "cg_per_step": info.get("cg_iterations_total", 0) / max(steps, 1),
        "cg_max": info.get("cg_iterations_max"),
        "h_explicit": info.get("h_explicit"),
        "cg_threads": info.get("cg_threads", 1),
        "support_max": float(np.nanmax(support)),
        "support_mean": float(np.nanmean(support)),
        "points": n * n,
        "cutoff_radius": h_cutoff_radius(
            float(a["param_a5"]), int(ds.sizes["cell"]), float(a.get("stepper_h_tol", DEFAULT_H_TOL))
        ),
        "dx": 50.0 / n,
    }
    if "elapsed" in ds:
        el = ds["elapsed"].values
        out["elapsed"] = {f"{float(tv):g}": float(e) for tv, e in zip(ds["time"].values, el)}
    if compare_n:
        coarse = _run_saved(fine_config(compare_n, t_end), out_dir, log)
        errs = run_errors(coarse, ds, [t_end], threshold)
        out["compare"] = {"grid": compare_n, "threshold": threshold, **{k: float(v[0]) for k, v in errs.items()}}
    return out


def report_fine(r: dict) -> str:
    n, t = r["grid"], r["t_end"]
    lines = [f"-- tumour on {n} x {n} (dx = {r['dx']:.3g}), dt = 0.002, t = {t:g}: {r['status']} --"]
    lines.append(
        f"  wall time {r['wall_time']:.1f} s = {r['wall_time'] / 60:.1f} min, {r['steps'] / r['wall_time']:.1f} "
        f"steps/s; CPU time of the stepping loop {r['compute']:.1f} s = {r['compute'] / 60:.1f} min "
        f"({_cpu_versus_wall(r)})"
    )
    if t < 30:
        per = r["compute"] / r["steps"]
        lines.append(
            f"  EXTRAPOLATED to t = 30 at the mean cost per step so far ({per * 1e3:.1f} ms): "
            f"{per * 15000 / 60:.1f} min (the cost per step grows as the cells spread: a lower estimate)"
        )
    lines.append(
        f"  feasible because f is updated only on the support of H (points within "
        f"{r['cutoff_radius']:.2f} of a cell): at most {r['support_max']:.0f} of {r['points']} points "
        f"({100 * r['support_max'] / r['points']:.1f} %), {r['support_mean']:.0f} on average;"
    )
    lines.append(
        f"  the fourth-order term is implicit only where H > {r['h_explicit']:.2g} (explicit Euler is stable "
        f"below), solved by CG in {r['cg_per_step']:.1f} iterations per step (max {r['cg_max']}); "
        f"dt = 0.002 is stable there while explicit Euler would need dt < "
        f"{_euler_dt_max(r['dx']):.2g} ({0.002 / _euler_dt_max(r['dx']):.0f} substeps)"
    )
    if "compare" in r:
        c = r["compare"]
        lines.append(
            f"  change from {c['grid']} x {c['grid']} to {n} x {n} at t = {t:g}: f RMS {c['field_l2']:.3g}, "
            f"f max {c['field_max']:.3g}, cells RMS {c['cells_rms']:.3g}, area of f < {c['threshold']:g} "
            f"{c['vessel_area']:.3g} (relative)"
        )
    return "\n".join(lines)


def _cpu_versus_wall(r: dict) -> str:
    threads = r.get("cg_threads", 1)
    if r["compute"] > r["wall_time"]:
        return f"CPU above wall: CG ran on {threads} threads"
    return (
        "wall above CPU: the process waited for a core, i.e. the machine was busy"
        if threads == 1
        else f"CG on {threads} threads, but wall above CPU: the machine was busy"
    )


def _euler_dt_max(dx: float) -> float:
    # deferred, start-up: `angio-sweep bench --help` loads no pydantic
    from ..config.steppers import explicit_dt_limit

    return explicit_dt_limit("euler", [dx, dx], 1.0, 1.0, 10.0)
