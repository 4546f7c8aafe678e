"""The wall rule (docs/model.md, departure 6) at each wall, in each dimension, for each boundary kind,
and the alignment term of a cell at a wall (a4 times the displacement after the wall rule)."""

import numpy as np
import pytest

from angio_sweep.model.cell_kernels import BOUNDARY_CODES, CELL_PARAM_ORDER, VEGF_NONE, cell_step, keep_in_domain
from angio_sweep.model.cells import GridGeometry, as3d

DOMAINS = {1: [(0.0, 10.0)], 2: [(0.0, 10.0), (-5.0, 4.0)], 3: [(0.0, 10.0), (-5.0, 4.0), (2.0, 7.0)]}
CASES = [
    (dim, axis, side, kind)
    for dim in (1, 2, 3)
    for axis in range(dim)
    for side in ("low", "high")
    for kind in ("reflect", "clamp", "none")
]


def _inside(domain):
    return np.array([lo + 0.37 * (hi - lo) for lo, hi in domain])


def _expected(kind, wall, past, sign):
    """A coordinate `past` beyond `wall` (sign -1 for the low wall, +1 for the high one)."""
    return {"reflect": wall - sign * past, "clamp": wall, "none": wall + sign * past}[kind]


@pytest.mark.parametrize(("dim", "axis", "side", "kind"), CASES)
def test_keep_in_domain_past_each_wall(dim, axis, side, kind):
    """0.3 past the wall: reflect -> 0.3 inside, clamp -> on the wall, none -> unchanged;
    the other coordinates are untouched."""
    domain = DOMAINS[dim]
    lo, hi = np.array(domain).T
    sign = -1.0 if side == "low" else 1.0
    wall = lo[axis] if side == "low" else hi[axis]
    x = _inside(domain)
    x[axis] = wall + sign * 0.3
    expected = x.copy()
    expected[axis] = _expected(kind, wall, 0.3, sign)
    x = x[None].copy()
    keep_in_domain(x, lo, hi, BOUNDARY_CODES[kind])
    np.testing.assert_allclose(x[0], expected, rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("kind", ["reflect", "clamp"])
def test_a_step_longer_than_the_domain_stays_inside(kind):
    lo, hi = np.array([0.0, -5.0]), np.array([10.0, 4.0])
    x = np.array([[-13.0, 2.0], [25.0, 2.0]])
    keep_in_domain(x, lo, hi, BOUNDARY_CODES[kind])
    np.testing.assert_array_equal(x, [[10.0, 2.0], [0.0, 2.0]] if kind == "reflect" else [[0.0, 2.0], [10.0, 2.0]])


def _params(**changes):
    p = {
        "a1": 4.0,
        "a2": 0.7,
        "a3": 1.3,
        "a4": 0.4,
        "M_q": 0.0,
        "q0": 2.0,
        "d_core": 2.0,
        "d_neutral": 3.0,
        "d_adh": 4.0,
        "d_reach": 6.0,
        "F_rep": 5.0,
        "F_att": 1.5,
        **changes,
    }
    return np.array([p[k] for k in CELL_PARAM_ORDER])


def _step_one_cell(dim, x0, q0, kind, dt=0.1):
    """One cell, f = 0 (phi = a1 = 4), grad f = 0, c = 0, no noise, M_q = 0."""
    domain = DOMAINS[dim]
    lo, hi = np.array(domain).T
    geo = GridGeometry.from_bounds(domain, (4,) * dim)
    x, q = np.array([x0], float), np.array([q0], float)
    zeta, v = np.zeros_like(x), np.empty_like(x)
    cell_step(
        x,
        q,
        zeta,
        np.zeros_like(x),
        as3d(np.zeros((4,) * dim)),
        geo.shape,
        geo.lo,
        geo.dx,
        lo,
        hi,
        _params(),
        VEGF_NONE,
        np.zeros(1),
        BOUNDARY_CODES[kind],
        dt,
        0.0,
        0.0,
        v,
    )
    return x[0], q[0], v[0]


@pytest.mark.parametrize(("dim", "axis", "side", "kind"), CASES)
def test_cell_step_across_each_wall(dim, axis, side, kind):
    """A cell 0.1 inside the wall, heading out at speed phi = 4 for dt = 0.1, lands 0.3 past it
    before the wall rule; afterwards reflect: 0.3 inside, clamp: on the wall, none: 0.3 out.
    The alignment follows the actual displacement: q^{n+1} - q^n = a4 (x^{n+1} - x^n)."""
    domain = DOMAINS[dim]
    lo, hi = np.array(domain).T
    sign = -1.0 if side == "low" else 1.0
    wall = lo[axis] if side == "low" else hi[axis]
    x0 = _inside(domain)
    x0[axis] = wall - sign * 0.1
    q0 = np.zeros(dim)
    q0[axis] = sign * 2.0  # |q| = q0 = 2 (and M_q = 0 anyway)
    x, q, v = _step_one_cell(dim, x0, q0, kind)
    assert v[axis] == pytest.approx(sign * 4.0, rel=1e-15)
    expected = x0.copy()
    expected[axis] = _expected(kind, wall, 0.3, sign)
    np.testing.assert_allclose(x, expected, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(q, q0 + 0.4 * (expected - x0), rtol=1e-13, atol=1e-13)


def test_alignment_at_a_wall_uses_the_displacement_after_the_wall_rule():
    """The numbers of the case above at the low x wall (x = 0.1, step -0.4):
    reflect: x -> 0.3, displacement +0.2, q_x = -2 + 0.4 * 0.2 = -1.92;
    clamp:   x -> 0,   displacement -0.1, q_x = -2 - 0.04 = -2.04;
    none:    x -> -0.3, displacement -0.4, q_x = -2 - 0.16 = -2.16 (= a4 dt v, the
    pre-wall step, which the other two kinds must not use)."""
    for kind, x_new, qx in (("reflect", 0.3, -1.92), ("clamp", 0.0, -2.04), ("none", -0.3, -2.16)):
        x, q, _ = _step_one_cell(2, [0.1, 1.0], [-2.0, 0.0], kind)
        assert x == pytest.approx([x_new, 1.0], abs=1e-14)
        assert q == pytest.approx([qx, 0.0], abs=1e-14)
