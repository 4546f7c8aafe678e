"""The tumour scene stepped by hand, without py-pde's Controller: states saved and restarted, solvers compared.

The profiling benchmarks (``phases``, ``guess``, ``solvers``, ``resolved``) step cells and field in the
tracker's order (the field's step from H^{n+1}, then the cells move and H is updated) through public
hooks only: ``SemiImplicitSolver.field_step`` and the cells' ``step`` and ``update_h``. A state (f, the
cells' positions, polarities, noise and step count) is saved as an ``.npz`` file, so that a long run's
state (say t = 6 of the 1000 x 1000 scene) is reached once and every variant starts from it::

    python -m angio_sweep.bench.stepping OUT_PREFIX T1 T2 ... [--n N] [--state FILE] [--mg]

steps from t = 0 (or ``--state``) and saves ``OUT_PREFIX_t<T>.npz`` at each time T.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from ..model.cells import CellSystem, GridGeometry
from ..model.pde import FibronectinPDE
from ..model.solvers import SemiImplicitSolver
from ..simulation.simulate import build_cells
from .fine import fine_config

STATE_KEYS = ("f", "x", "q", "zeta", "steps")


@dataclass
class HandStepped:
    """A run stepped by hand: its configuration, geometry, cells, solver, field step and 3-D f and H."""

    config: object
    geometry: GridGeometry
    cells: CellSystem
    solver: SemiImplicitSolver
    step: object
    f3: np.ndarray
    h3: np.ndarray

    def advance(self, n_steps: int) -> tuple[float, float]:
        """``n_steps`` steps; returns the wall seconds of the field's steps and of the cells' (with H)."""
        field = cells = 0.0
        for _ in range(n_steps):
            t0 = time.perf_counter()
            self.step(self.f3, self.h3, self.cells, 0.0)  # f^{n+1} from H^{n+1}; then the cells move
            t1 = time.perf_counter()
            self.cells.step(self.f3)
            self.cells.update_h(self.h3)
            field += t1 - t0
            cells += time.perf_counter() - t1
        return field, cells

    def state(self) -> dict:
        """A copy of the state (``STATE_KEYS``)."""
        c = self.cells
        return {"f": self.f3.copy(), "x": c.x.copy(), "q": c.q.copy(), "zeta": c.zeta.copy(), "steps": c.steps}

    def save(self, path) -> None:
        np.savez(path, **self.state())

    @property
    def t(self) -> float:
        return self.cells.steps * self.config.time.dt


def load_state(path) -> dict:
    """A state saved by ``HandStepped.save``."""
    with np.load(path) as z:
        return {k: z[k] for k in STATE_KEYS}


def hand_stepped(
    config, state: dict | None = None, support_margin: float | None = None, **solver_options
) -> HandStepped:
    """``config``'s cells and semi-implicit solver from ``state`` (None: t = 0), H up to date.

    ``solver_options`` are ``SemiImplicitSolver``'s (``threaded``, ``preconditioner``, ``initial_guess``,
    ``mg_rebuild_every``, ``mg_degree``, ``rtol``, ``maxiter``, ``explicit_safety``); those not given come
    from ``config.stepper``. The cells' cut-off (``h_tol``) is the configuration's; ``support_margin`` pads
    their support (None: the package's).
    """
    geometry = GridGeometry.from_bounds(config.grid.domain, config.grid.shape)
    cells = build_cells(config, geometry, support_margin)
    f3 = np.ones(tuple(geometry.shape))
    h3 = np.zeros(tuple(geometry.shape))
    if state is not None:
        f3[...] = state["f"]
        cells.x[...] = state["x"]
        cells.q[...] = state["q"]
        cells.zeta[...] = state["zeta"]
        cells.steps = int(state["steps"])
    cells.update_h(h3)
    st = config.stepper
    options = {
        "rtol": st.cg_rtol,
        "maxiter": st.cg_maxiter,
        "explicit_safety": st.explicit_safety,
        "preconditioner": st.preconditioner,
        "initial_guess": st.cg_initial_guess,
        "mg_rebuild_every": st.mg_rebuild_every,
        "mg_degree": st.mg_degree,
        **solver_options,
    }
    p = config.params
    eq = FibronectinPDE(D=p.D, M=p.M, mu=p.mu, space_order=st.space_order)
    solver = SemiImplicitSolver(eq, cells=cells, **options)
    solver.info["dt"] = config.time.dt
    step = solver.field_step(geometry, config.time.dt)
    return HandStepped(config, geometry, cells, solver, step, f3, h3)


def tumour(
    n: int = 1000,
    state: dict | None = None,
    stepper: dict | None = None,
    support_margin: float | None = None,
    **solver_options,
) -> HandStepped:
    """The fine-grid tumour scene (``fine.fine_config``: mu = 10, M = 1, noise off, dt = 0.002) on n x n,
    with ``stepper`` settings (e.g. ``{"h_tol": 1e-8}``) on top of the defaults."""
    config = fine_config(n, 30.0)
    if stepper:
        config = config.model_copy(update={"stepper": config.stepper.model_copy(update=stepper)})
    return hand_stepped(config, state, support_margin, **solver_options)


MULTIGRID = {"preconditioner": "multigrid", "initial_guess": "extrapolated", "mg_rebuild_every": 100, "mg_degree": 1}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m angio_sweep.bench.stepping", description=__doc__.splitlines()[0])
    parser.add_argument("prefix", help="states go to PREFIX_t<T>.npz")
    parser.add_argument("times", type=float, nargs="+", metavar="T", help="times at which to save the state")
    parser.add_argument("--n", type=int, default=1000, help="grid n x n (default 1000)")
    parser.add_argument("--state", help="start from this saved state (default: t = 0)")
    parser.add_argument(
        "--mg", action="store_true", help="multigrid-CG, extrapolated guess (default: Jacobi-CG, serial)"
    )
    args = parser.parse_args(argv)
    options = {**MULTIGRID, "threaded": False} if args.mg else {"preconditioner": "jacobi", "threaded": False}
    run = tumour(args.n, load_state(args.state) if args.state else None, **options)
    info = run.solver.info
    for t in args.times:
        n = int(round(t / run.config.time.dt)) - run.cells.steps
        its0 = info["cg_iterations_total"]
        w0 = time.perf_counter()
        field, cells = run.advance(n)
        mg = {k: v for k, v in info.items() if k.startswith("mg_")}
        print(
            f"t = {t:g}: {n} steps, wall {time.perf_counter() - w0:.1f} s (field {field:.1f} s, cells {cells:.1f} s), "
            f"CG mean {(info['cg_iterations_total'] - its0) / max(n, 1):.1f} max {info['cg_iterations_max']}, "
            f"support {run.cells.n_support} {mg}",
            flush=True,
        )
        run.save(f"{args.prefix}_t{t:g}.npz")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
