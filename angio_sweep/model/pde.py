"""The fibronectin equation as a py-pde PDE class.

    df/dt = H [ M lap( w'(f) - D lap f ) - mu f ],   w'(f) = 2 f (f - 1)(2 f - 1)

with Neumann conditions on f and on the chemical potential w'(f) - D lap f.
The sign of the fourth-order term is the thermodynamically consistent one
(docs/model.md, departure 1; the paper's ``D lap f + w'`` is anti-diffusive).

The Laplacian is py-pde's own (second order) or, with ``space_order = 4``, the
fourth-order stencil (-1, 16, -30, 16, -1) / (12 dx^2) per axis with mirror ghosts
(``model.stencil``): in numpy for ``evolution_rate``, compiled for ``make_evolution_rate``.

The state is a FieldCollection [f, H]. H is carried in the state, with zero
rate, so that compiled right-hand sides see the H the cell tracker writes every
step (numba would freeze an H array captured in a closure).
"""

from __future__ import annotations

import numpy as np
from pde import FieldCollection, PDEBase, ScalarField

from .stencil import laplace_full, stencil_width

BC = "neumann"  # n.grad f = 0 and n.grad(w' - D lap f) = 0: eqs 2.10, 2.11


def w_prime(f):
    return 2.0 * f * (f - 1.0) * (2.0 * f - 1.0)


def laplace4_numpy(u: np.ndarray, dx) -> np.ndarray:
    """The fourth-order Neumann Laplacian of the d-dim array ``u``: (-1, 16, -30, 16, -1) / (12 dx^2) per axis.

    The ghosts are the field continued evenly across each wall (numpy's ``symmetric``
    padding: u[-1] = u[0], u[-2] = u[1]); an axis of one point contributes nothing.
    """
    u = np.asarray(u, float)
    out = np.zeros_like(u)
    for a, h in enumerate(dx):
        n = u.shape[a]
        if n == 1:
            continue
        pad = [(0, 0)] * u.ndim
        pad[a] = (2, 2)
        g = np.pad(u, pad, mode="symmetric")
        part = [np.take(g, np.arange(s, s + n), axis=a) for s in range(5)]
        out += (-part[0] + 16 * part[1] - 30 * part[2] + 16 * part[3] - part[4]) / (12.0 * h * h)
    return out


class FibronectinPDE(PDEBase):
    """Cahn-Hilliard fibronectin with cell-driven degradation, gated by H."""

    check_implementation = True

    def __init__(self, D: float = 1.0, M: float = 1.0, mu: float = 10.0, space_order: int = 2):
        super().__init__()
        self.D = float(D)
        self.M = float(M)
        self.mu = float(mu)
        stencil_width(space_order)  # 2 or 4, else a clear error
        self.space_order = int(space_order)

    def _laplace(self, field: ScalarField) -> ScalarField:
        if self.space_order == 2:
            return field.laplace(bc=BC)
        return ScalarField(field.grid, laplace4_numpy(field.data, field.grid.discretization))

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
            chem = w_prime(f) - self.D * self._laplace(f)
            rate = rate + self.M * self._laplace(chem)
        rate = h * rate
        rate.label = "f rate"
        zero = ScalarField(h.grid, 0.0, label="H rate")
        return FieldCollection([rate, zero])

    def make_evolution_rate(self, state: FieldCollection, backend):  # type: ignore[override]
        """Compiled right-hand side; H is read from the state every call."""
        grid = state.grid
        D, M, mu = self.D, self.M, self.mu
        pointwise = self.is_pointwise
        if self.space_order == 4:
            return _fourth_order_rate(grid, D, M, mu, pointwise)
        laplace = grid.make_operator("laplace", bc=BC, backend=backend, dtype=state.dtype)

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


def _fourth_order_rate(grid, D: float, M: float, mu: float, pointwise: bool):
    """make_evolution_rate's function with the fourth-order stencil (``stencil.laplace_full``, compiled)."""
    shape3 = tuple(grid.shape) + (1,) * (3 - grid.dim)
    shape_arr = np.array(shape3, np.int64)
    inv_dx2 = np.zeros(3)
    inv_dx2[: grid.dim] = 1.0 / np.asarray(grid.discretization, float) ** 2

    def pde_rhs(state_data, t=0):
        f = state_data[0]
        h = state_data[1]
        out = np.zeros_like(state_data)
        if pointwise:
            out[0] = -mu * h * f
            return out
        f3 = np.ascontiguousarray(f).reshape(shape3)
        lap = np.empty(shape3)
        laplace_full(f3, shape_arr, inv_dx2, 4, lap)
        chem = 2.0 * f3 * (f3 - 1.0) * (2.0 * f3 - 1.0) - D * lap
        laplace_full(chem, shape_arr, inv_dx2, 4, lap)
        out[0] = h * (M * lap.reshape(f.shape) - mu * f)
        return out

    return pde_rhs


def make_state(grid, f0, h0) -> FieldCollection:
    return FieldCollection([ScalarField(grid, f0, label="f"), ScalarField(grid, h0, label="H")])
