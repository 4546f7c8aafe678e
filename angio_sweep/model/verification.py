"""Field-only solves and a manufactured solution, for verifying the steppers.

``solve_field`` advances f with a fixed H (no cells) through py-pde's
Controller with any of the project's or py-pde's solvers. ``Manufactured``
is a smooth exact solution f_e = a + b g(t) cos(k_x x) cos(k_y y) of the field
equation plus a source S, with a space-varying H, satisfying both Neumann
conditions on a box [0, Lx] x [0, Ly].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pde

from .cells import CellSystem, GridGeometry, NoiseSource, as3d
from .field_kernels import full_rate
from .params import default_params
from .pde import FibronectinPDE, make_state
from .solvers import SemiImplicitSolver


def solve_field(grid: pde.CartesianGrid, f0, h, field_pde: FibronectinPDE, solver, t_end: float, dt: float):
    """f at t_end from f0 with the fixed kernel ``h``; returns (f array, solver.info)."""
    state = make_state(grid, f0, h)
    controller = pde.Controller(solver, t_range=t_end, tracker=None)
    final = controller.run(state, dt=dt)
    return np.array(final.data[0]), solver.info


def discrete_rate(f: np.ndarray, h: np.ndarray, dx, D: float, M: float, mu: float, order: int = 2) -> np.ndarray:
    """H (M L(w'(f) - D L f) - mu f) with the project's discrete Neumann Laplacian of ``order``."""
    geometry = GridGeometry.from_bounds([[0.0, n * d] for n, d in zip(f.shape, dx)], list(f.shape))
    f3 = as3d(np.ascontiguousarray(f, float))
    out = np.zeros_like(f3)
    full_rate(
        f3,
        as3d(np.ascontiguousarray(h, float)),
        geometry.shape,
        geometry.inv_dx2,
        D,
        M,
        mu,
        np.zeros_like(f3),
        out,
        order,
    )
    return out.reshape(f.shape)


@dataclass
class Manufactured:
    """f_e(x, y, t) = a + b exp(-t) cos(kx x) cos(ky y) on [0, Lx] x [0, Ly], with
    H(x, y) = 1 + 0.5 cos(pi x / Lx) sin(pi y / (2 Ly))^2 (space-varying, > 0), or,
    with ``peaked``, H = 1e-4 + exp(-|x - (1, 1)| / 0.4): like a cell's kernel, so
    that part of the grid falls below the explicit limit and is stepped explicitly."""

    lx: float = 4.0
    ly: float = 4.0
    a: float = 0.5
    b: float = 0.3
    D: float = 1.0
    M: float = 1.0
    mu: float = 1.0
    peaked: bool = False

    @property
    def kx(self):
        return np.pi / self.lx

    @property
    def ky(self):
        return np.pi / self.ly

    def grid(self, n: int) -> pde.CartesianGrid:
        return pde.CartesianGrid([[0, self.lx], [0, self.ly]], [n, n])

    def mesh(self, grid):
        x, y = grid.axes_coords
        return np.meshgrid(x, y, indexing="ij")

    def h(self, grid):
        x, y = self.mesh(grid)
        if self.peaked:
            return 1e-4 + np.exp(-np.hypot(x - 1.0, y - 1.0) / 0.4)
        return 1.0 + 0.5 * np.cos(np.pi * x / self.lx) * np.sin(np.pi * y / (2 * self.ly)) ** 2

    def f(self, grid, t):
        x, y = self.mesh(grid)
        return self.a + self.b * np.exp(-t) * np.cos(self.kx * x) * np.cos(self.ky * y)

    def rate(self, grid, t, with_h: bool = True):
        """The continuous H R(f_e) = H (M lap(w'(f_e) - D lap f_e) - mu f_e) (without H: R(f_e))."""
        x, y = self.mesh(grid)
        fe = self.f(grid, t)
        g = self.b * np.exp(-t)
        phi = np.cos(self.kx * x) * np.cos(self.ky * y)
        kappa = self.kx**2 + self.ky**2
        grad2 = (self.kx * np.sin(self.kx * x) * np.cos(self.ky * y)) ** 2 + (
            self.ky * np.cos(self.kx * x) * np.sin(self.ky * y)
        ) ** 2
        w2 = 12 * fe**2 - 12 * fe + 2
        w3 = 24 * fe - 12
        lap_wprime = w2 * (-kappa * g * phi) + w3 * g**2 * grad2
        rate = self.M * (lap_wprime - self.D * kappa**2 * g * phi) - self.mu * fe
        return self.h(grid) * rate if with_h else rate

    def source(self, grid, t, discrete: bool = False, order: int = 2):
        """S = df_e/dt - H R(f_e), with the continuous R or (discrete=True) the grid's own (of ``order``)."""
        x, y = self.mesh(grid)
        if discrete:
            rate = discrete_rate(self.f(grid, t), self.h(grid), grid.discretization, self.D, self.M, self.mu, order)
        else:
            rate = self.rate(grid, t)
        return -self.b * np.exp(-t) * np.cos(self.kx * x) * np.cos(self.ky * y) - rate


def held_cells_field(
    domain,
    shape,
    positions,
    t_end: float,
    dt: float,
    space_order: int = 2,
    *,
    a5: float = 0.1,
    D: float = 1.0,
    M: float = 1.0,
    mu: float = 10.0,
    h_tol: float = 1e-8,
) -> np.ndarray:
    """f at t_end from f = 1 under cells held still at ``positions`` (N, d): the field step alone, H fixed.

    The production semi-implicit stepper (its defaults) on the cells' cut-off support. The degraded mass
    int (1 - f) of such runs on several grids measures the field's grid error where a cell acts.
    """

    geometry = GridGeometry.from_bounds(domain, list(shape))
    x = np.atleast_2d(np.asarray(positions, float))
    noise = NoiseSource("paper", 0.0, 0.1, dt, np.random.default_rng(0), x.shape)
    cells = CellSystem(
        x,
        np.ones_like(x),
        default_params() | {"a5": a5},
        geometry,
        domain,
        0,
        np.zeros(1),
        "reflect",
        dt,
        noise,
        h_tol,
        space_order=space_order,
    )
    grid = pde.CartesianGrid(domain, list(shape))
    state = make_state(grid, 1.0, 0.0)
    cells.update_h(as3d(state.data[1]))
    eq = FibronectinPDE(D=D, M=M, mu=mu, space_order=space_order)
    solver = SemiImplicitSolver(eq, cells=cells)
    stepper = solver.make_stepper(state, dt)
    stepper(state, 0.0, t_end)
    return np.array(state.data[0])
