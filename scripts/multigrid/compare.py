"""Baseline (Jacobi-CG) against the alternatives from one saved 1000^2 state, in one process.

python scripts/multigrid/compare.py STATE.npz STEPS variant [variant ...]
variants: jacobi, jacobi-x (extrapolated guess), jacobi-3 (three-step guess), mg, mg-x, mg-3, with optional
:rtol=..,:K=..,:deg=..,:threaded
"""

import sys
import time

import numpy as np

sys.path.insert(0, "scripts/multigrid")
from harness import advance, setup  # noqa: E402


def parse(v):
    name, *opts = v.split(":")
    kw = dict(o.split("=") if "=" in o else (o, "1") for o in opts)
    return name, kw


def run(state, steps, variant):
    name, kw = parse(variant)
    solver_kw = dict(threaded="threaded" in kw)
    if name.startswith("mg"):
        solver_kw["preconditioner"] = "multigrid"
        solver_kw["mg_rebuild_every"] = int(kw.get("K", 100))
        solver_kw["mg_degree"] = int(kw.get("deg", 1))
    solver_kw["initial_guess"] = {"x": "extrapolated", "3": "three-step"}.get(name.rsplit("-", 1)[-1], "previous")
    config, geometry, cells, solver, step, f3, h3 = setup(state=state, **solver_kw)
    if "rtol" in kw:
        solver.rtol = float(kw["rtol"])
        step = solver._make_step(None, geometry, 0.002)
    step(f3, h3, cells, 0.0)  # compile / warm up outside the timing (state moves one step: same for all)
    cells.step(f3)
    cells.update_h(h3)
    i0 = solver.info["cg_iterations_total"]
    solver.info["cg_iterations_max"] = 0
    t0 = time.perf_counter()
    c0 = time.process_time()
    ts, tc = advance(cells, step, f3, h3, steps)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    its = (solver.info["cg_iterations_total"] - i0) / steps
    extra = {k: v for k, v in solver.info.items() if k.startswith("mg_")}
    print(
        f"{variant:28s} wall {wall:7.2f}s cpu {cpu:7.2f}s solve {ts:7.2f}s cells+H {tc:6.2f}s  cg mean {its:6.1f} max "
        f"{solver.info['cg_iterations_max']:4d} {extra}",
        flush=True,
    )
    return f3.copy(), cells.x.copy()


if __name__ == "__main__":
    state, steps, variants = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    out = {}
    for v in variants:
        out[v] = run(state, steps, v)
    ref_f, ref_x = out[variants[0]]
    for v in variants[1:]:
        f, x = out[v]
        print(
            f"{v:28s} vs {variants[0]}: max |df| {np.abs(f - ref_f).max():.3g}  max |dx| {np.abs(x - ref_x).max():.3g}"
        )
