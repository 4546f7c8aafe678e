"""The field steppers a run can use, as schema models, and the field dt limits of py-pde's solvers.

``SemiImplicitStepper`` and ``PointwiseStepper`` are this project's solvers
(``model.solvers``, their defaults ``model.settings``); ``PyPdeStepper`` is one of
py-pde's stock solvers on the same PDE class, for comparison.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from ..model.settings import SEMI_IMPLICIT_DEFAULTS, explicit_h_limit
from .base import StrictModel

# bound on the omitted part of H, which sets the support's radius a5 ln(N / h_tol) (1e-12 before 0.4.0):
# at 1e-8 it moves the tumour scene's answer 10^5 times less than the time error at dt = 0.002
# (tests/model/test_convergence.py, docs/notebook/2026-12-22-resolved-run-multigrid.md); the py-pde solvers use it too
DEFAULT_H_TOL = 1e-8


def h_tol_of(stepper) -> float:
    """The cut-off of H a stepper runs with (py-pde's solvers have no h_tol of their own: the default)."""
    return getattr(stepper, "h_tol", DEFAULT_H_TOL)


SPACE_ORDER_TEXT = (
    "order of the field's Laplacian and of how the cells sense f and grad f: 4 ((-1, 16, -30, 16, -1) / "
    "12 dx^2 per axis, cubic interpolation of fourth-order differences) or 2 (the 5-point Laplacian, "
    "multilinear interpolation of central differences); both with mirror ghosts at the walls"
)

# the semi-implicit stepper's default order: on the tumour scene at 256^2, dt = 0.002, t = 10, mu = 10 the
# fourth-order field and sensing are 9-24 times closer to the resolved run than the 5-point ones, for
# 1.3-2 times the cost (docs/notebook/2026-12-23-fourth-order.md)
DEFAULT_SPACE_ORDER = 4
# py-pde's solvers stay at 2: they are there to compare time integrators and stability limits, and the
# studies that use them are second order; at 4 explicit Euler's limit is 0.57 times as large and a
# field step costs 1.3 times as much (128^2), 2.3 times the cost per unit of time at the limit
PYPDE_SPACE_ORDER = 2

STEPPER_NAME_TEXT = "the field solver: auto, semi-implicit, pointwise-exact (M = 0 only) or pypde (py-pde's solvers)"


def space_order_field(default: int = DEFAULT_SPACE_ORDER):
    return Field(default, description=f"{SPACE_ORDER_TEXT}; default {default}")


class SemiImplicitStepper(StrictModel):
    """Eq. 3.4: fourth-order term and -mu f implicit, w'(f) explicit, times H^{n+1}.

    Solved on the points where H > h_tol (f is unchanged elsewhere, which
    differs from the full update by at most dt * h_tol * |rate| per step): by
    preconditioned CG where H is large, by explicit Euler where H is below
    ``explicit_safety`` times the explicit stability limit.
    """

    name: Literal["semi-implicit"] = Field("semi-implicit", description=STEPPER_NAME_TEXT)
    h_tol: float = Field(
        DEFAULT_H_TOL, gt=0, lt=1, description="bound on the omitted part of H (sets the support's radius)"
    )
    cg_rtol: float = Field(
        SEMI_IMPLICIT_DEFAULTS["cg_rtol"],
        gt=0,
        lt=1,
        description="relative CG residual; at 1000^2, dt = 0.002, t = 30 it moves f by 2e-8 "
        "and the cells by 5e-8 at most, 10^5 times below the time error (tests/model/test_convergence.py)",
    )
    cg_maxiter: int = Field(
        SEMI_IMPLICIT_DEFAULTS["cg_maxiter"], ge=1, description="conjugate-gradient iterations allowed per step"
    )
    explicit_safety: float = Field(
        SEMI_IMPLICIT_DEFAULTS["explicit_safety"],
        ge=0,
        lt=1,
        description="explicit Euler where H < this times its stability limit; 0: implicit everywhere",
    )
    preconditioner: Literal["auto", "jacobi", "multigrid"] = Field(
        SEMI_IMPLICIT_DEFAULTS["preconditioner"],
        description="of the CG solve: multigrid takes ~8 iterations a step at 1000^2 (15 at rtol 1e-8) "
        "where Jacobi takes ~210 (at rtol 1e-8); 'auto' uses multigrid on implicit sets of "
        "solvers.AUTO_MG_MIN_POINTS or more (1000^2), Jacobi below (256^2, 512^2: there Jacobi-CG is the cheaper solve)",
    )
    cg_initial_guess: Literal["zero", "previous", "extrapolated", "three-step"] = Field(
        SEMI_IMPLICIT_DEFAULTS["cg_initial_guess"],
        description="CG's start, predicted from the last steps' increments: 0 ('zero'), d^n ('previous'), "
        "2 d^n - d^{n-1} ('extrapolated'), d^n + d^{n-1} - d^{n-2} ('three-step', the "
        "default: also exact for a period-2 part, as of a cell bouncing on a reflecting wall; "
        "tumour scene, t = 30: 5.4 iterations a step at 1000^2 where 'extrapolated' takes 6.5, 12.9 at 512^2 for 27.1)",
    )
    mg_rebuild_every: int = Field(
        SEMI_IMPLICIT_DEFAULTS["mg_rebuild_every"],
        ge=1,
        description="multigrid: steps between rebuilds of the coarse levels",
    )
    mg_degree: int = Field(
        SEMI_IMPLICIT_DEFAULTS["mg_degree"], ge=1, le=8, description="multigrid: degree of the Chebyshev smoother"
    )
    space_order: Literal[2, 4] = space_order_field()
    time_order: Literal[1, 2] = Field(
        SEMI_IMPLICIT_DEFAULTS["time_order"],
        description="order in dt of the coupled step: 1 (eqs 3.1-3.4: explicit Euler for the cells, "
        "the semi-implicit Euler step for f) or 2 (Adams-Bashforth 2 for the cells, semi-implicit BDF2 "
        "with w'(f) extrapolated for f; the first step is first order); the same solve, "
        "at 2 dt / 3, each step",
    )


class PointwiseStepper(StrictModel):
    """M = 0 only: the exact update f <- f exp(-mu H dt)."""

    name: Literal["pointwise-exact"] = Field("pointwise-exact", description=STEPPER_NAME_TEXT)
    h_tol: float = Field(
        DEFAULT_H_TOL, gt=0, lt=1, description="bound on the omitted part of H (sets the support's radius)"
    )
    space_order: Literal[2, 4] = Field(
        2,
        description="order of how the cells sense f and grad f (the pointwise "
        "update has no Laplacian): 2 (multilinear interpolation of "
        "central differences) or 4 (cubic interpolation of "
        "fourth-order differences)",
    )


PYPDE_SOLVERS = ("euler", "runge-kutta", "implicit", "crank-nicolson", "adams-bashforth", "scipy")


class PyPdeStepper(StrictModel):
    """One of py-pde's stock solvers on the same PDE class, for comparison."""

    name: Literal["pypde"] = Field("pypde", description=STEPPER_NAME_TEXT)
    solver: Literal["euler", "runge-kutta", "implicit", "crank-nicolson", "adams-bashforth", "scipy"] = Field(
        "euler", description="which of py-pde's stock solvers"
    )
    substeps: int = Field(1, ge=1, description="field steps per cell step (field dt = dt / substeps)")
    adaptive: bool = Field(False, description="py-pde's adaptive time stepping")
    backend: Literal["numba", "numpy"] = Field("numba", description="py-pde's compiled (numba) or numpy operators")
    allow_unstable: bool = Field(
        False, description="accept a field dt past the explicit stability limit (for stability studies)"
    )
    maxiter: int = Field(
        100,
        ge=1,
        description="implicit, crank-nicolson: fixed-point iterations allowed per field step (py-pde's default)",
    )
    maxerror: float = Field(
        1e-4,
        gt=0,
        description="implicit, crank-nicolson: the iteration stops when one iteration changes the state "
        "(f and H, every grid point) by less than this, RMS (py-pde's default)",
    )
    space_order: Literal[2, 4] = space_order_field(PYPDE_SPACE_ORDER)

    @model_validator(mode="after")
    def _fixed_point_options(self):
        """maxiter and maxerror belong to the fixed-point solvers: elsewhere they would be silently ignored."""
        changed = [k for k in ("maxiter", "maxerror") if getattr(self, k) != type(self).model_fields[k].default]
        if changed and self.solver not in FIXED_POINT_SOLVERS:
            raise ValueError(
                f"{' and '.join(changed)} apply to the fixed-point solvers ({', '.join(FIXED_POINT_SOLVERS)}) "
                f"only, got solver '{self.solver}'"
            )
        return self


EXPLICIT_SOLVERS = ("euler", "runge-kutta", "adams-bashforth")
# py-pde's implicit solvers iterate y <- y_n + dt (theta F(y) + (1 - theta) F(y_n)) to a fixed point
# (pde/solvers/implicit.py, crank_nicolson.py): no linear solve, so their dt is limited like an explicit one's
FIXED_POINT_SOLVERS = ("implicit", "crank-nicolson")
LIMITED_SOLVERS = EXPLICIT_SOLVERS + FIXED_POINT_SOLVERS
SOLVER_TEXT = {
    "euler": "explicit Euler",
    "runge-kutta": "Runge-Kutta 4",
    "adams-bashforth": "Adams-Bashforth 2",
    "implicit": "implicit Euler",
    "crank-nicolson": "Crank-Nicolson",
    "scipy": "scipy solve_ivp",
}


StepperConfig = Annotated[SemiImplicitStepper | PointwiseStepper | PyPdeStepper, Field(discriminator="name")]
STEPPER_NAMES = ("auto", "semi-implicit", "pointwise-exact", "pypde")


# Largest dt |lambda| for a real negative eigenvalue lambda of the linearised rate (H L^2 and the
# rest: real and <= 0 for H >= 0, w'' > 0). Explicit: the extent of the stability region on the
# negative real axis, Euler |1 + z| <= 1 (2), classic RK4 (2.785), Adams-Bashforth 2 (1: its region
# is [-1, 0] there, half Euler's). Fixed point: the iteration contracts, dt theta |lambda| < 1:
# implicit Euler (theta = 1: 1, half Euler's), Crank-Nicolson (theta = 1/2: 2, Euler's own).
_REAL_AXIS_EXTENT = {"euler": 2.0, "runge-kutta": 2.785, "adams-bashforth": 1.0, "implicit": 1.0, "crank-nicolson": 2.0}


def field_dt_limit(solver: str, spacing, D: float, M: float, mu: float, order: int = 2) -> float:
    """Largest field dt at H = 1 for a py-pde solver of LIMITED_SOLVERS (inf when nothing limits it).

    Explicit solvers are stable below it; the fixed-point iteration of
    implicit and Crank-Nicolson converges below it.
    ``model.settings.explicit_h_limit`` gives the Euler bound as an H limit at a
    given dt, H dt (M D rho^2 + 2 M rho + mu) <= 2, so ``dt * limit`` is the
    largest dt at H = 1 whatever dt is passed; other schemes scale it by their
    extent on the negative real axis (``_REAL_AXIS_EXTENT``). H exceeds 1
    only where cells overlap, so this is a necessary condition, not a sufficient one. ``order``: the
    Laplacian's (a fourth-order one has a spectral radius 4/3 larger, so a limit (3/4)^2 as large).
    """
    euler = explicit_h_limit(spacing, 1.0, D, M, mu, order=order)
    return float(euler) * _REAL_AXIS_EXTENT[solver] / 2.0


def explicit_dt_limit(solver: str, spacing, D: float, M: float, mu: float, order: int = 2) -> float:
    """``field_dt_limit`` of an explicit solver (EXPLICIT_SOLVERS): its stability limit at H = 1."""
    if solver not in EXPLICIT_SOLVERS:
        raise ValueError(f"expected an explicit solver ({', '.join(EXPLICIT_SOLVERS)}), got {solver!r}")
    return field_dt_limit(solver, spacing, D, M, mu, order)
