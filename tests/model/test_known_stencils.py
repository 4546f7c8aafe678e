"""The stencils against values known in closed form: a quadratic's Laplacian on grids with dx != dy (and in
d = 1 and 3), the bilaplacian's diagonal of an interior point, the spectral radius and the explicit bound
in d = 1."""

from __future__ import annotations

import numpy as np
import pytest

from angio_sweep.model import bilaplacian, stencil
from angio_sweep.model.cells import GridGeometry, as3d
from angio_sweep.model.settings import explicit_h_limit


def _centres(domain, shape):
    return [lo + (np.arange(n) + 0.5) * (hi - lo) / n for (lo, hi), n in zip(domain, shape)]


@pytest.mark.parametrize("order", [2, 4])
@pytest.mark.parametrize(
    ("domain", "shape"),
    [
        ([[0.0, 3.0]], [12]),  # d = 1, dx = 0.25
        ([[0.0, 4.0], [0.0, 9.0]], [16, 12]),  # dx = 0.25, dy = 0.75
        ([[0.0, 2.0], [0.0, 6.0], [0.0, 1.5]], [8, 12, 6]),  # 0.25, 0.5, 0.25
    ],
)
def test_the_laplacian_of_a_quadratic_is_exact_away_from_the_walls(order, domain, shape):
    """u = sum_a c_a x_a^2: L u = 2 sum_a c_a at every point whose stencil stays inside the grid (both
    orders are exact on quadratics); each axis weighted by its own 1/dx_a^2."""
    coeffs = [1.0, -3.0, 0.5][: len(shape)]
    axes = np.meshgrid(*_centres(domain, shape), indexing="ij")
    u = sum(c * x**2 for c, x in zip(coeffs, axes))
    g = GridGeometry.from_bounds(domain, shape)
    out = np.zeros_like(as3d(u))
    stencil.laplace_full(as3d(u), g.shape, g.inv_dx2, order, out)
    inner = tuple(slice(order // 2, n - order // 2) for n in shape)
    np.testing.assert_allclose(out.reshape(u.shape)[inner], 2 * sum(coeffs), rtol=1e-9)


@pytest.mark.parametrize(("dx", "dy"), [(0.25, 0.5), (0.5, 0.25)])
def test_the_bilaplacian_diagonal_and_spectral_radius_on_an_anisotropic_grid(dx, dy):
    """An interior point of the 5-point L: (L^2)_pp = (6 / dx^4 + 6 / dy^4 + 8 / (dx^2 dy^2)) from the
    squared symbols; the radius is 4 / dx^2 + 4 / dy^2 (order 2) and 16/3 of each (order 4)."""
    g = GridGeometry.from_bounds([[0.0, 10 * dx], [0.0, 10 * dy]], [10, 10])
    want = 6 / dx**4 + 6 / dy**4 + 8 / (dx**2 * dy**2)
    assert bilaplacian.bilaplace_diagonal_at(5, 5, 0, g.shape, g.inv_dx2) == pytest.approx(want, rel=1e-12)
    assert stencil.spectral_radius(g.inv_dx2, 2) == pytest.approx(4 / dx**2 + 4 / dy**2, rel=1e-12)
    assert stencil.spectral_radius(g.inv_dx2, 4) == pytest.approx(16 / 3 * (1 / dx**2 + 1 / dy**2), rel=1e-12)


def test_the_explicit_bound_in_one_dimension():
    """d = 1, D = M = 1, mu = 0: dt H (rho^2 + 2 rho) <= 2 with rho = 4 / dx^2 (order 2), 16 / (3 dx^2) (4)."""
    dx, dt = 0.5, 1e-3
    for order, rho in ((2, 4 / dx**2), (4, 16 / (3 * dx**2))):
        assert explicit_h_limit([dx], dt, 1.0, 1.0, 0.0, order=order) == pytest.approx(
            2 / (dt * (rho**2 + 2 * rho)), rel=1e-14
        )
    assert explicit_h_limit([dx], dt, 0.0, 0.0, 0.0) == np.inf  # nothing to bound
