"""Field steppers as py-pde solvers.

``SemiImplicitSolver`` (eq. 3.4) and ``PointwiseExactSolver`` (M = 0) are
``pde.SolverBase`` subclasses, so ``pde.Controller`` drives them exactly like
py-pde's stock solvers (which stay selectable for comparison). They build their
stepper from compiled kernels that take every parameter as an argument and are
cached on disk, so no run recompiles anything.

Both update f only on the support of H (points within the cut-off radius of a
cell); elsewhere the exact update differs from 1 by at most dt * h_tol * |rate|.
"""

from __future__ import annotations

import numpy as np
from pde.solvers.base import SolverBase

from .cells import STAMP_LAYER2, CellSystem, GridGeometry, as3d
from .cg import GUESS_DEPTH, GuessHistory
from .field_kernels import FieldStep, pointwise_exact_step, semi_implicit_step
from .multigrid import MultigridPreconditioner
from .second_order import EXPLICIT_LIMIT_FACTOR, TIME_ORDERS, StepMemory

# the solver's defaults are the configuration's (one place: settings, declared by config.steppers)
from .settings import SEMI_IMPLICIT_DEFAULTS as _DEFAULTS
from .settings import explicit_h_limit
from .stencil import stencil_width, support_stencil

PRECONDITIONERS = ("auto", "jacobi", "multigrid")
# "auto": multigrid from this many implicit points. Measured (tumour, CPU per solve): at 512^2 (2,500
# implicit points) Jacobi-CG took 4.5 ms against multigrid's 8.3 ms; at 1000^2 (18,500) multigrid took
# 44 ms against Jacobi's ~85-125 ms. The threshold sits between the two.
AUTO_MG_MIN_POINTS = 8192


class SimulationFailed(RuntimeError):
    """A run blew up or a solve did not converge; carries the step and reason."""

    def __init__(self, reason: str, step: int | None = None, t: float | None = None):
        self.reason = reason
        self.step = step
        self.t = t
        where = f" at step {step} (t = {t:g})" if step is not None and t is not None else ""
        super().__init__(f"{reason}{where}")


class _StaticSupport:
    """Support of H > 0 read from the state itself, for use without a CellSystem."""

    def __init__(self, size: int, order: int = 2):
        self._stamp = np.zeros(size, np.int64)
        self._mark = 0
        self.ring = np.zeros(size, np.int64)
        self.nb = np.zeros((size, stencil_width(order)), np.int64)
        self.coords = np.zeros((size, 3), np.int64)
        self._local = np.zeros(size, np.int64)

    def refresh(self, h3: np.ndarray, geometry: GridGeometry):
        self._mark += 1
        self.support = np.flatnonzero(h3 > 0).astype(np.int64)
        self.n_support = self.support.size
        self._stamp[self.support] = self._mark
        self.coords[: self.n_support] = np.column_stack(np.unravel_index(self.support, h3.shape))
        self.n_ring, self.n_halo = support_stencil(
            self.support,
            self.n_support,
            geometry.shape,
            self._stamp,
            self._mark,
            STAMP_LAYER2,
            self.ring,
            self._local,
            self.nb,
            self.coords,
        )


class _SupportSolverBase(SolverBase):
    """Shared set-up: geometry, where the support comes from, per-step statistics."""

    def __init__(self, pde, *, cells: CellSystem | None = None, forcing=None, backend: str = "numba"):
        super().__init__(pde, backend=backend)
        self.cells = cells
        self.forcing = forcing  # callable t -> 3-D array (as3d of the field), manufactured solutions only

    def _geometry(self, state) -> GridGeometry:
        grid = state.grid
        return GridGeometry.from_bounds([list(a) for a in grid.axes_bounds], list(grid.shape))

    def _support(self, h3, geometry, static):
        if self.cells is not None:
            return self.cells
        static.refresh(h3, geometry)
        return static

    def field_step(self, geometry: GridGeometry, dt: float):
        """The field's step alone, ``step(f3, h3, support, t_new)``: f^n -> f^{n+1} in place from H^{n+1}.

        For hand-stepping without py-pde's Controller (``bench.stepping``): the caller then moves the
        cells and updates H, in the tracker's order. The same step ``make_stepper`` repeats.
        """
        return self._make_step(None, geometry, float(dt))

    def make_stepper(self, state, dt=None):
        if dt is None:
            raise ValueError(f"{type(self).__name__} needs an explicit dt")
        self.info["dt"] = float(dt)
        self.info["steps"] = 0
        self.info["dt_adaptive"] = False
        self.info["stochastic"] = False
        geometry = self._geometry(state)
        step = self._make_step(state, geometry, float(dt))
        static = _StaticSupport(geometry.size, self.pde.space_order)

        def stepper(state, t_start: float, t_end: float) -> float:
            steps = max(1, round((t_end - t_start) / dt))
            f3 = as3d(state.data[0])
            h3 = as3d(state.data[1])
            t = t_start
            for _ in range(steps):
                support = self._support(h3, geometry, static)
                step(f3, h3, support, t + dt)
                t += dt
            self.info["steps"] += steps
            if self.cells is not None:  # how often the padded support was rebuilt (cells.SUPPORT_MARGIN)
                self.info["support_margin"] = self.cells.support_margin
                self.info["support_builds"] = self.cells.support_builds
            return t

        return stepper


class SemiImplicitSolver(_SupportSolverBase):
    """Eq. 3.4: L^2 and -mu f implicit, w'(f) explicit, all times H^{n+1}.

    The SPD system (1/H + dt(M D L^2 + mu)) d = dt R(f^n) for the increment d is
    solved by Jacobi-preconditioned CG where H exceeds ``explicit_safety`` times
    the explicit stability limit; where H is smaller (most of the support: H
    decays like exp(-r/a5)) explicit Euler is stable and is used instead, its
    increments entering the implicit solve as known neighbour values. Linearised
    about f, the implicit part amplifies a Fourier mode by at most
    1 + dt H M max(-w'')/(4D) per step (the physical spinodal growth), so
    dt = 0.002 is stable on any grid. ``explicit_safety = 0`` solves eq. 3.4 on
    the whole support. ``threaded`` spreads CG over numba's threads on implicit
    sets of THREADED_MIN_POINTS or more (grids of about 1000 x 1000); the thread
    count is numba's (NUMBA_NUM_THREADS; the most used is recorded as ``cg_threads``), an execution
    setting like OMP_NUM_THREADS, not part of a run's identity: it changes the
    summation order, so results agree to rounding (about 1e-15), not bit for bit.

    ``preconditioner``: "jacobi" (the original), "auto" (multigrid on implicit sets of
    AUTO_MG_MIN_POINTS or more, Jacobi below: the step's choice is counted in
    ``mg_steps``) or "multigrid" (one V-cycle per
    CG iteration, ``multigrid.MultigridPreconditioner``: coarse levels rebuilt
    every ``mg_rebuild_every`` steps or when the cells have moved off them,
    Chebyshev smoothing of degree ``mg_degree``; implicit sets under 1024 points
    still use Jacobi). ``initial_guess`` names CG's start, a prediction from the
    increments of earlier steps (``field_kernels.GUESS_DEPTH``: "zero", "previous",
    "extrapolated" or "three-step"). Both change the answer only within the CG tolerance ``rtol``; both are
    recorded in ``info`` (``preconditioner``, ``initial_guess``, ``mg_*``), with
    ``cg_iterations_mean`` and ``cg_iterations_max``. ``time_order`` 2 makes every step
    after the first the semi-implicit BDF2 step of ``second_order`` (the cells must then
    take AB2 steps: ``CellSystem(time_order=2)``); 1 is eq. 3.4 as above.
    """

    name = "angio-semi-implicit"

    def __init__(
        self,
        pde,
        *,
        cells=None,
        rtol: float = _DEFAULTS["cg_rtol"],
        maxiter: int = _DEFAULTS["cg_maxiter"],
        explicit_safety: float = _DEFAULTS["explicit_safety"],
        threaded: bool = True,
        forcing=None,
        backend="numba",
        preconditioner: str = _DEFAULTS["preconditioner"],
        initial_guess: str = _DEFAULTS["cg_initial_guess"],
        mg_rebuild_every: int = _DEFAULTS["mg_rebuild_every"],
        mg_degree: int = _DEFAULTS["mg_degree"],
        time_order: int = _DEFAULTS["time_order"],
    ):
        super().__init__(pde, cells=cells, forcing=forcing, backend=backend)
        if time_order not in TIME_ORDERS:
            raise ValueError(f"time_order must be one of {TIME_ORDERS}, got {time_order!r}")
        self.time_order = int(time_order)
        self.info["time_order"] = self.time_order
        if preconditioner not in PRECONDITIONERS:
            raise ValueError(f"preconditioner must be one of {PRECONDITIONERS}, got {preconditioner!r}")
        self.preconditioner = preconditioner
        if initial_guess not in GUESS_DEPTH:
            raise ValueError(f"initial_guess must be one of {tuple(GUESS_DEPTH)}, got {initial_guess!r}")
        self.initial_guess = initial_guess
        self.mg_rebuild_every = int(mg_rebuild_every)
        self.mg_degree = int(mg_degree)
        self.info["preconditioner"] = preconditioner
        self.info["initial_guess"] = initial_guess
        self.threaded = bool(threaded)
        self.info["cg_threads"] = 1  # threads the CG ran on, at most (more only on large implicit sets)
        self._report = {}
        self.rtol = float(rtol)
        self.maxiter = int(maxiter)
        self.explicit_safety = float(explicit_safety)
        self.info["cg_iterations_max"] = 0
        self.info["cg_iterations_total"] = 0

    def _make_step(self, state, geometry: GridGeometry, dt: float):
        pde = self.pde
        inv_dx2 = geometry.inv_dx2
        no_forcing = np.zeros((0, 0, 0))
        history = GuessHistory(GUESS_DEPTH[self.initial_guess], geometry.size)  # depth 0 ("zero"): no planes
        mg = None
        if self.preconditioner != "jacobi":
            min_points = AUTO_MG_MIN_POINTS if self.preconditioner == "auto" else MultigridPreconditioner().min_points
            mg = MultigridPreconditioner(
                rebuild_every=self.mg_rebuild_every, degree=self.mg_degree, min_points=min_points
            )
        info = self.info
        if mg is not None:
            info.update(
                mg_rebuild_every=mg.rebuild_every,
                mg_degree=mg.degree,
                mg_builds=0,
                mg_build_time=0.0,
                mg_levels=0,
                mg_steps=0,
                mg_min_points=mg.min_points,
            )
        order = pde.space_order
        if self.cells is not None and self.cells.nb.shape[1] != stencil_width(order):
            raise ValueError(f"the cells' support stencil is for another order than the PDE's space_order {order}")
        h_explicit = self.explicit_safety * explicit_h_limit(
            geometry.dx[: geometry.dim], dt, pde.D, pde.M, pde.mu, order=order
        )
        memory = None
        if self.time_order == 2:
            h_explicit *= EXPLICIT_LIMIT_FACTOR
            memory = StepMemory(geometry.shape)
        self.info["h_explicit"] = float(h_explicit)
        self.info["space_order"] = order
        settings = FieldStep(
            geometry.shape, inv_dx2, pde.D, pde.M, pde.mu, dt, h_explicit, self.rtol, self.maxiter, self.threaded, mg
        )
        rtol, maxiter = self.rtol, self.maxiter

        def step(f3, h3, support, t_new):
            forcing = no_forcing if self.forcing is None else self.forcing(t_new)
            iterations = semi_implicit_step(f3, h3, support, settings, history, forcing, self._report, memory)
            info["cg_threads"] = max(info["cg_threads"], self._report.get("threads", 1))
            if iterations < 0:
                raise SimulationFailed(f"conjugate gradients did not reach rtol {rtol:g} in {maxiter} iterations")
            info["cg_iterations_total"] += iterations
            info["cg_steps"] = info.get("cg_steps", 0) + 1
            info["cg_iterations_mean"] = info["cg_iterations_total"] / info["cg_steps"]
            if iterations > info["cg_iterations_max"]:
                info["cg_iterations_max"] = iterations
            if mg is not None:
                info["mg_steps"] += self._report.get("preconditioner") == "multigrid"
                info.update(
                    mg_builds=mg.builds, mg_build_time=mg.build_time, mg_levels=max(info["mg_levels"], mg.levels)
                )

        return step


class PointwiseExactSolver(_SupportSolverBase):
    """M = 0 (the ODE model): f <- f exp(-mu H^{n+1} dt) where H > 0; nothing is solved."""

    name = "angio-pointwise-exact"

    def _make_step(self, state, geometry: GridGeometry, dt: float):
        if not self.pde.is_pointwise:
            raise ValueError(f"PointwiseExactSolver solves M = 0 only, got M = {self.pde.M}")
        mu = self.pde.mu

        def step(f3, h3, support, t_new):
            pointwise_exact_step(f3, h3, support.n_support, support.coords, mu, dt)

        return step
