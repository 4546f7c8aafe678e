"""The field steppers' numerical settings that the schema declares and checks: defaults and the explicit bound.

``solvers.SemiImplicitSolver`` takes its defaults from ``SEMI_IMPLICIT_DEFAULTS``
and ``config.steppers.SemiImplicitStepper`` declares the same (one place: here).
Plain Python and numpy, so that validating an experiment file imports neither
py-pde nor numba.
"""

from __future__ import annotations

from typing import Literal, TypedDict

import numpy as np


class SemiImplicitDefaults(TypedDict):
    cg_rtol: float
    cg_maxiter: int
    explicit_safety: float
    preconditioner: Literal["auto", "jacobi", "multigrid"]
    cg_initial_guess: Literal["zero", "previous", "extrapolated", "three-step"]
    mg_rebuild_every: int
    mg_degree: int
    time_order: Literal[1, 2]


SEMI_IMPLICIT_DEFAULTS: SemiImplicitDefaults = {
    "cg_rtol": 1e-6,
    "cg_maxiter": 2000,
    "explicit_safety": 0.5,
    "preconditioner": "auto",
    "cg_initial_guess": "three-step",
    "mg_rebuild_every": 100,
    "mg_degree": 1,
    "time_order": 1,
}


# largest |eigenvalue| per axis of the Neumann Laplacian times dx^2, by its order: the symbols at the
# highest mode of (1, -2, 1) and (-1, 16, -30, 16, -1) / 12 (``model.stencil.spectral_radius``, which
# this module does not import: it is read at validation time, before any kernel is needed)
_SPECTRAL_RADIUS_PER_AXIS = {2: 4.0, 4: 16.0 / 3.0}


def explicit_h_limit(dx, dt: float, D: float, M: float, mu: float, w2_max: float = 2.0, order: int = 2) -> float:
    """Largest H for which explicit Euler of the field equation is stable at ``dt``.

    Frozen-coefficient bound: dt H (M D rho^2 + M w2_max rho + mu) <= 2 with
    rho the spectral radius of the Neumann Laplacian of ``order`` (4 sum_a 1/dx_a^2
    for order 2, 16/3 sum_a 1/dx_a^2 for order 4) and w2_max a bound of |w''(f)|
    (2 on [0, 1]). For D = M = 1, mu = 0, order 2 this is the bound
    dt < dx^4 / (8 d^2 D M H) of docs/model.md, with the w'' term.
    """
    rho = _SPECTRAL_RADIUS_PER_AXIS[order] * float(np.sum(1.0 / np.asarray(dx, float) ** 2))
    denom = dt * (M * D * rho**2 + M * w2_max * rho + mu)
    return np.inf if denom == 0 else 2.0 / denom
