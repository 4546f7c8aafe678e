"""Step the 1000^2 tumour scene by hand (no Controller) to time the field solve and save/restore states."""

from __future__ import annotations

import sys
import time

import numpy as np

from angio_sweep.bench.fine import fine_config
from angio_sweep.model.cells import GridGeometry
from angio_sweep.model.pde import FibronectinPDE
from angio_sweep.model.solvers import SemiImplicitSolver
from angio_sweep.simulation.simulate import build_cells


def setup(n=1000, t_end=30.0, state=None, **solver_kw):
    config = fine_config(n, t_end)
    geometry = GridGeometry.from_bounds(config.grid.domain, config.grid.shape)
    cells = build_cells(config, geometry)
    p = config.params
    pde_ = FibronectinPDE(D=p.D, M=p.M, mu=p.mu)
    f3 = np.ones(tuple(geometry.shape))
    h3 = np.zeros(tuple(geometry.shape))
    if state is not None:
        z = np.load(state)
        f3[...] = z["f"]
        cells.x[...] = z["x"]
        cells.q[...] = z["q"]
        cells.zeta[...] = z["zeta"]
        cells.steps = int(z["steps"])
    cells.update_h(h3)
    solver = SemiImplicitSolver(
        pde_,
        cells=cells,
        rtol=config.stepper.cg_rtol,
        maxiter=config.stepper.cg_maxiter,
        explicit_safety=config.stepper.explicit_safety,
        **solver_kw,
    )
    solver.info["dt"] = config.time.dt
    step = solver._make_step(None, geometry, config.time.dt)
    return config, geometry, cells, solver, step, f3, h3


def advance(cells, step, f3, h3, n_steps, dt=0.002, its=None):
    tc = ts = 0.0
    for _ in range(n_steps):
        # the solver's step computes f^{n+1} from H^{n+1}; the cells then move (tracker order)
        t0 = time.perf_counter()
        step(f3, h3, cells, 0.0)
        t1 = time.perf_counter()
        cells.step(f3)
        cells.update_h(h3)
        t2 = time.perf_counter()
        ts += t1 - t0
        tc += t2 - t1
    return ts, tc


def save(path, cells, f3):
    np.savez(path, f=f3, x=cells.x, q=cells.q, zeta=cells.zeta, steps=cells.steps)


if __name__ == "__main__":
    # python scripts/multigrid/harness.py OUT_PREFIX T1 T2 ... : baseline run from t=0 saving states at each T
    # --state FILE starts there; --mg uses the multigrid preconditioner (extrapolated guess)
    args = sys.argv[1:]
    state = None
    kw = dict(threaded=False)
    if "--state" in args:
        k = args.index("--state")
        state = args[k + 1]
        del args[k : k + 2]
    if "--mg" in args:
        args.remove("--mg")
        kw.update(preconditioner="multigrid", initial_guess="extrapolated", mg_rebuild_every=100, mg_degree=1)
    prefix = args[0]
    marks = [float(a) for a in args[1:]]
    config, geometry, cells, solver, step, f3, h3 = setup(state=state, **kw)
    done = cells.steps
    for T in marks:
        n = int(round(T / 0.002)) - done
        it0 = solver.info["cg_iterations_total"]
        w0 = time.perf_counter()
        ts, tc = advance(cells, step, f3, h3, n)
        w = time.perf_counter() - w0
        done += n
        print(
            f"t={T}: {n} steps wall {w:.1f}s solve {ts:.1f}s cells {tc:.1f}s  cg mean "
            f"{(solver.info['cg_iterations_total'] - it0) / n:.1f} max {solver.info['cg_iterations_max']} "
            f"support {cells.n_support} {dict((k, v) for k, v in solver.info.items() if k.startswith('mg_'))}",
            flush=True,
        )
        save(f"{prefix}_t{T:g}.npz", cells, f3)
