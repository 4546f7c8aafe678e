"""The fibronectin equation as a py-pde PDE class.

    df/dt = H [ M lap( w'(f) - D lap f ) - mu f ],   w'(f) = 2 f (f - 1)(2 f - 1)

with Neumann conditions on f and on the chemical potential w'(f) - D lap f.
The sign of the fourth-order term is the thermodynamically consistent one
(docs/model.md, departure 1; the paper's ``D lap f + w'`` is anti-diffusive).

The state is a FieldCollection [f, H]. H is carried in the state, with zero
rate, so that compiled right-hand sides see the H the cell tracker writes every
step (numba would freeze an H array captured in a closure).
"""

from __future__ import annotations

import numpy as np
from pde import FieldCollection, PDEBase, ScalarField

BC = "neumann"  # n.grad f = 0 and n.grad(w' - D lap f) = 0: eqs 2.10, 2.11


def w_prime(f):
    return 2.0 * f * (f - 1.0) * (2.0 * f - 1.0)


class FibronectinPDE(PDEBase):
    """Cahn-Hilliard fibronectin with cell-driven degradation, gated by H."""

    check_implementation = True

    def __init__(self, D: float = 1.0, M: float = 1.0, mu: float = 10.0):
        super().__init__()
        self.D = float(D)
        self.M = float(M)
        self.mu = float(mu)

    @property
    def expression(self) -> str:
        return f"H * ({self.M} * ∇²(w'(f) - {self.D} * ∇²f) - {self.mu} * f)"

    @property
    def is_pointwise(self) -> bool:
        """M = 0: no spatial coupling, df/dt = -mu H f at every point."""
        return self.M == 0

    def evolution_rate(self, state: FieldCollection, t: float = 0) -> FieldCollection:  # type: ignore[override]
        f, h = state
        rate = -self.mu * f
        if not self.is_pointwise:
            chem = w_prime(f) - self.D * f.laplace(bc=BC)
            rate = rate + self.M * chem.laplace(bc=BC)
        rate = h * rate
        rate.label = "f rate"
        zero = ScalarField(h.grid, 0.0, label="H rate")
        return FieldCollection([rate, zero])

    def make_evolution_rate(self, state: FieldCollection, backend):  # type: ignore[override]
        """Compiled right-hand side; H is read from the state every call."""
        grid = state.grid
        laplace = grid.make_operator("laplace", bc=BC, backend=backend, dtype=state.dtype)
        D, M, mu = self.D, self.M, self.mu
        pointwise = self.is_pointwise

        def pde_rhs(state_data, t=0):
            f = state_data[0]
            h = state_data[1]
            out = np.zeros_like(state_data)
            if pointwise:
                out[0] = -mu * h * f
            else:
                chem = 2.0 * f * (f - 1.0) * (2.0 * f - 1.0) - D * laplace(f)
                out[0] = h * (M * laplace(chem) - mu * f)
            return out

        return pde_rhs


def make_state(grid, f0, h0) -> FieldCollection:
    return FieldCollection([ScalarField(grid, f0, label="f"), ScalarField(grid, h0, label="H")])
