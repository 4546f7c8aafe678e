"""The kernels' grid geometry, to the value: spacings per axis (dx != dy), d = 1 padded to 3 axes, and H's cut-off."""

import math

import numpy as np
import pytest

from angio_sweep.model.cells import GridGeometry, h_cutoff_radius


def test_an_anisotropic_grid_has_its_own_spacing_per_axis():
    g = GridGeometry.from_bounds([[0.0, 4.0], [1.0, 4.0]], [8, 12])
    assert g.dim == 2 and g.size == 96
    np.testing.assert_array_equal(g.shape, [8, 12, 1])
    np.testing.assert_array_equal(g.lo, [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(g.dx, [0.5, 0.25, 1.0])
    np.testing.assert_array_equal(g.inv_dx2, [4.0, 16.0, 0.0])  # the padded axis has no neighbours
    assert g.cell_volume == 0.125
    np.testing.assert_array_equal(g.hi, [4.0, 4.0, 1.0])


def test_a_line_is_padded_to_three_axes():
    g = GridGeometry.from_bounds([[-1.0, 2.0]], [6])
    assert g.dim == 1 and g.size == 6
    np.testing.assert_array_equal(g.shape, [6, 1, 1])
    np.testing.assert_array_equal(g.dx, [0.5, 1.0, 1.0])
    np.testing.assert_array_equal(g.inv_dx2, [4.0, 0.0, 0.0])
    assert g.cell_volume == 0.5  # a length in d = 1
    np.testing.assert_array_equal(g.hi, [2.0, 1.0, 1.0])


def test_the_cut_off_radius_leaves_out_at_most_h_tol_of_h():
    """N cells each omitting exp(-R / a5) = h_tol / N: R = a5 ln(N / h_tol); no cell counts as one."""
    assert h_cutoff_radius(0.5, 20, 1e-3) == pytest.approx(0.5 * math.log(2e4), rel=1e-15)
    assert 20 * math.exp(-h_cutoff_radius(0.5, 20, 1e-3) / 0.5) == pytest.approx(1e-3, rel=1e-12)
    assert h_cutoff_radius(0.5, 0, 1e-3) == h_cutoff_radius(0.5, 1, 1e-3) == pytest.approx(0.5 * math.log(1e3))
