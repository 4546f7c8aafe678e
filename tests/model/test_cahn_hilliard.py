"""Pure Cahn-Hilliard (H = 1, mu = 0): conservation, energy decay, and py-pde's CahnHilliardPDE."""

import numpy as np
import pde
import pytest

from angio_sweep.model.cells import GridGeometry, as3d
from angio_sweep.model.field_kernels import field_summary
from angio_sweep.model.pde import FibronectinPDE
from angio_sweep.model.solvers import SemiImplicitSolver
from angio_sweep.model.verification import solve_field

DOMAIN = [[0.0, 16.0], [0.0, 16.0]]


def _spinodal_field(shape, rng):
    return 0.5 + 0.05 * rng.standard_normal(shape)


def _energy(f, geometry, D=1.0, order=2):
    return field_summary(as3d(f), geometry.shape, geometry.inv_dx2, D, geometry.cell_volume, order)[1]


@pytest.mark.parametrize("order", [2, 4])
def test_mass_conserved_to_round_off_and_energy_never_increases(rng, order):
    """Both Laplacians: L has zero column sums (the mirror ghosts fold the stencil back), so the CG iterates
    keep the sum; the energy is the discrete functional of that L (``field_summary``)."""
    shape = [64, 64]
    grid = pde.CartesianGrid(DOMAIN, shape)
    geometry = GridGeometry.from_bounds(DOMAIN, shape)
    f = _spinodal_field(shape, rng)
    eq = FibronectinPDE(D=1.0, M=1.0, mu=0.0, space_order=order)
    mass0 = f.sum()
    energies = [_energy(f, geometry, order=order)]
    for _ in range(40):  # 40 x 25 steps of the paper's dt = 0.002, through spinodal decomposition
        f, _info = solve_field(grid, f, 1.0, eq, SemiImplicitSolver(eq, explicit_safety=0.0, rtol=1e-10), 0.05, 0.002)
        energies.append(_energy(f, geometry, order=order))
        # every CG iterate lies in the Krylov space of zero-sum vectors: the sum moves only by round-off
        assert abs(f.sum() - mass0) <= 1e-12 * mass0 * 1000
    assert np.all(np.diff(energies) <= 1e-12 * abs(energies[0]))
    assert energies[-1] < 0.9 * energies[0]  # it did evolve


def _pypde_cahn_hilliard(c0, grid, t_end, dt):
    eq = pde.CahnHilliardPDE(interface_width=1.0, bc_c="neumann", bc_mu="neumann")
    state = pde.ScalarField(grid, c0)
    return eq.solve(state, t_range=t_end, dt=dt, solver="euler", tracker=None, backend="numba").data


def test_agrees_with_pypde_cahn_hilliard_at_first_order(rng):
    """c = 2 f - 1 turns our equation into py-pde's dc/dt = lap(c^3 - c - D lap c).

    Both use the same 5-point Neumann Laplacian, so they differ by time error
    only: py-pde's explicit Euler at a tiny dt is the reference, and the
    semi-implicit scheme must approach it at first order in dt.
    """
    shape = [32, 32]
    domain = [[0.0, 8.0], [0.0, 8.0]]
    grid = pde.CartesianGrid(domain, shape)
    f0 = _spinodal_field(shape, rng)
    t_end = 0.2
    dx = 8.0 / 32
    dt_ref = 0.1 * dx**4 / (8 * 4)  # a tenth of the explicit limit (c^3 - c has |w''| <= 2 here)
    reference = (_pypde_cahn_hilliard(2 * f0 - 1, grid, t_end, dt_ref) + 1) / 2
    eq = FibronectinPDE(D=1.0, M=1.0, mu=0.0)
    dts = [0.004, 0.002, 0.001, 0.0005]
    errors = []
    for dt in dts:
        f, _ = solve_field(grid, f0, 1.0, eq, SemiImplicitSolver(eq, explicit_safety=0.0, rtol=1e-12), t_end, dt)
        errors.append(np.abs(f - reference).max())
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert 0.85 < slope < 1.15, (errors, slope)
    # py-pde's own first-order error at dt_ref is ~dt_ref/0.0005 of ours at the finest dt: negligible
    assert errors[-1] < 0.05 * np.abs(f0 - reference).max()
