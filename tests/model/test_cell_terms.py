"""Every term of the cell model (eqs 2.1-2.7, steps 3.1-3.3) by itself, against an exact value.

Each test sets up a case where one term alone decides a number, with parameters
away from 1 (a1 = 3, a2 = 0.7, a3 = 1.3, a4 = 0.4, M_q = 0.6, ...) so that a wrong
factor, a wrong sign or a term taken at the wrong time changes the number.
"""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from angio_sweep.config.schema import GaussianVegf, LinearVegf, NoVegf
from angio_sweep.model.cell_kernels import (
    CELL_PARAM_ORDER,
    VEGF_GAUSSIAN,
    VEGF_LINEAR,
    VEGF_NONE,
    cell_step,
    cell_velocity,
    g1,
    interpolate_field,
    vegf_at,
)
from angio_sweep.model.cells import GridGeometry, as3d
from angio_sweep.simulation.inputs import vegf_field

EPS = np.finfo(float).eps
BASE = {
    "a1": 3.0,
    "a2": 0.7,
    "a3": 1.3,
    "a4": 0.4,
    "M_q": 0.6,
    "q0": 2.0,
    "d_core": 2.0,
    "d_neutral": 3.0,
    "d_adh": 4.0,
    "d_reach": 6.0,
    "F_rep": 5.0,
    "F_att": 1.5,
}
RADII = tuple(BASE[k] for k in ("d_core", "d_neutral", "d_adh", "d_reach", "F_rep", "F_att"))
DOMAIN = [(0.0, 10.0), (0.0, 8.0)]
GEO = GridGeometry.from_bounds(DOMAIN, (20, 16))  # dx = 0.5: centres at 0.25, 0.75, ...
LO, HI = np.array(DOMAIN).T


def _prm(**changes):
    p = {**BASE, **changes}
    return np.array([p[k] for k in CELL_PARAM_ORDER])


def _uniform(value):
    return np.full((20, 16), float(value))


def _sampled(fun, geo=GEO):
    """fun evaluated at the cell centres of the grid."""
    axes = [geo.lo[a] + (np.arange(geo.shape[a]) + 0.5) * geo.dx[a] for a in range(geo.dim)]
    return fun(*np.meshgrid(*axes, indexing="ij"))


def _velocity(x, q, f, **changes):
    x, q = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(q, float))
    out = np.empty_like(x)
    cell_velocity(x, q, as3d(f), GEO.shape, GEO.lo, GEO.dx, _prm(**changes), out)
    return out


NO_VEGF = (VEGF_NONE, np.zeros(1))


def _step(x, q, f, dt=0.01, vegf=NO_VEGF, zeta=None, xi=None, decay=0.0, scale=0.0, boundary=2, **changes):
    """One cell_step; returns (x^{n+1}, q^{n+1}, zeta^n, v^n)."""
    x, q = np.array(np.atleast_2d(x), float), np.array(np.atleast_2d(q), float)
    zeta = np.zeros_like(x) if zeta is None else np.array(np.atleast_2d(zeta), float)
    xi = np.zeros_like(x) if xi is None else np.array(np.atleast_2d(xi), float)
    v = np.empty_like(x)
    cell_step(
        x,
        q,
        zeta,
        xi,
        as3d(f),
        GEO.shape,
        GEO.lo,
        GEO.dx,
        LO,
        HI,
        _prm(**changes),
        vegf[0],
        np.asarray(vegf[1], float),
        boundary,
        dt,
        decay,
        scale,
        v,
    )
    return x, q, zeta, v


# --- VEGF ---------------------------------------------------------------------------------


def _third_derivative_bound(amplitude, rate):
    """max over u of |d^3/du^3 amplitude exp(-rate u^2)| (bounds every axis's c''')."""
    g3 = lambda u: -abs(amplitude * (12 * rate**2 * u - 8 * rate**3 * u**3) * np.exp(-rate * u * u))  # noqa: E731
    width = 1 / np.sqrt(rate)
    return max(-minimize_scalar(g3, bounds=(0, b * width), method="bounded").fun for b in (0.8, 1.5, 3))


VEGF_CASES = {
    "none": (VEGF_NONE, lambda d: np.zeros(1), lambda x, p: 0.0 * x[..., 0], 0.0),
    "linear": (VEGF_LINEAR, lambda d: np.r_[3.5, [100.0, -7.0, 2.5][:d]], lambda x, p: p[0] + x @ p[1:], 0.0),
    "gaussian": (
        VEGF_GAUSSIAN,
        lambda d: np.r_[1000.0, 0.05, [4.0, -1.0, 2.0][:d]],
        lambda x, p: p[0] * np.exp(-p[1] * np.sum((x - p[2:]) ** 2, axis=-1)),
        _third_derivative_bound(1000.0, 0.05),
    ),
}


@pytest.mark.parametrize("name", list(VEGF_CASES))
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_vegf_value_and_gradient_against_formula_and_central_difference(rng, name, dim):
    """c = the profile's formula (rtol 1e-14); grad c = central difference of c, to within
    its truncation error h^2 max|c'''| / 6 plus the round-off 2 eps max|c| / h."""
    kind, make, formula, c3 = VEGF_CASES[name]
    vprm = make(dim)
    h = 1e-3
    grad, scratch = np.empty(dim), np.empty(dim)
    for x in rng.uniform(-3, 9, (10, dim)):
        c = vegf_at(x, kind, vprm, grad)
        assert c == pytest.approx(formula(x, vprm), rel=1e-14, abs=1e-300)
        for a in range(dim):
            e = np.eye(dim)[a] * h
            up, down = vegf_at(x + e, kind, vprm, scratch), vegf_at(x - e, kind, vprm, scratch)
            fd = (up - down) / (2 * h)
            tol = h * h * c3 / 6 + 2 * EPS * max(abs(up), abs(down), abs(c)) / h
            assert abs(grad[a] - fd) <= tol, (a, grad[a], fd, tol)
            if name != "none":
                assert tol < 1e-4 * abs(grad[a]) + 1e-9  # the check can see a wrong factor
    if name == "gaussian":  # the analytic gradient at one point, by hand
        x = np.array([5.0, 1.0, 0.0][:dim])
        r2 = np.sum((x - vprm[2:]) ** 2)
        vegf_at(x, kind, vprm, grad)
        np.testing.assert_allclose(grad, -2 * 0.05 * (x - vprm[2:]) * 1000 * np.exp(-0.05 * r2), rtol=1e-14)


def test_scene_vegf_profiles_through_their_encoding():
    """The config objects reach the kernel with the right parameters (c = 100 x; the tumour)."""
    pts = np.array([[10.0, 3.0], [40.0, -5.0]])
    c, g = vegf_field(LinearVegf(slope=[100.0, 0.0], offset=2.0), pts)
    np.testing.assert_array_equal(c, [1002.0, 4002.0])
    np.testing.assert_array_equal(g, [[100.0, 0.0], [100.0, 0.0]])
    c, g = vegf_field(GaussianVegf(amplitude=1000.0, rate=0.001, centre=[50.0, 0.0]), pts)
    u = pts - [50.0, 0.0]
    expected = 1000.0 * np.exp(-0.001 * np.sum(u * u, axis=1))
    np.testing.assert_allclose(c, expected, rtol=1e-14)
    np.testing.assert_allclose(g, -2 * 0.001 * u * expected[:, None], rtol=1e-14)
    c, g = vegf_field(NoVegf(), pts)
    assert np.all(c == 0) and np.all(g == 0)


# --- f and grad f at a cell (multilinear interpolation of cell-centred values) ----------------


def _interp(f, x, geo=GEO):
    grad = np.empty(geo.dim)
    return interpolate_field(as3d(f), geo.shape, geo.lo, geo.dx, np.asarray(x, float), grad), grad


def test_f_and_grad_f_exact_on_a_linear_field():
    """f = 0.2 + 0.03 x - 0.05 y: the interpolant and the central differences are exact
    where the stencil touches no wall node."""
    f = _sampled(lambda x, y: 0.2 + 0.03 * x - 0.05 * y)
    for x in ([3.3, 4.1], [0.8, 7.2], [9.2, 0.8], [5.0, 4.0]):
        value, grad = _interp(f, x)
        assert value == pytest.approx(0.2 + 0.03 * x[0] - 0.05 * x[1], rel=1e-14)
        np.testing.assert_allclose(grad, [0.03, -0.05], rtol=1e-12)


def test_grad_f_exact_on_a_quadratic_field_and_f_off_by_the_interpolation_error():
    """f = 0.1 + 0.02 x + 0.03 y + 0.004 x^2 - 0.006 y^2 + 0.005 x y.

    Central differences are exact for quadratics and the multilinear interpolant is
    exact for the resulting (bi)linear gradient: grad f = (0.02 + 0.008 x + 0.005 y,
    0.03 - 0.012 y + 0.005 x) exactly. f itself is off by the interpolation error of
    the squares: + 0.004 (x - x_i)(x_{i+1} - x) - 0.006 (y - y_j)(y_{j+1} - y)
    (x y is bilinear: reproduced exactly).
    """
    fun = lambda x, y: 0.1 + 0.02 * x + 0.03 * y + 0.004 * x**2 - 0.006 * y**2 + 0.005 * x * y  # noqa: E731
    f = _sampled(fun)
    for px, py in ([3.3, 4.1], [1.0, 6.6], [8.9, 1.2]):
        value, grad = _interp(f, [px, py])
        xi = np.floor(px / 0.5 - 0.5) * 0.5 + 0.25  # the centres below the point
        yj = np.floor(py / 0.5 - 0.5) * 0.5 + 0.25
        expected = fun(px, py) + 0.004 * (px - xi) * (xi + 0.5 - px) - 0.006 * (py - yj) * (yj + 0.5 - py)
        assert value == pytest.approx(expected, rel=1e-13)
        np.testing.assert_allclose(grad, [0.02 + 0.008 * px + 0.005 * py, 0.03 - 0.012 * py + 0.005 * px], rtol=1e-12)


@pytest.mark.parametrize("dim", [1, 3])
def test_f_and_grad_f_exact_on_linear_fields_in_other_dimensions(dim):
    domain = [(0.0, 10.0), (-4.0, 4.0), (1.0, 5.0)][:dim]
    geo = GridGeometry.from_bounds(domain, (10, 8, 4)[:dim])
    slope = np.array([0.03, -0.02, 0.05])[:dim]
    f = _sampled(lambda *xs: 0.5 + sum(s * x for s, x in zip(slope, xs)), geo)
    x = np.array([4.3, 0.7, 2.9])[:dim]
    value, grad = _interp(f, x, geo)
    assert value == pytest.approx(0.5 + slope @ x, rel=1e-14)
    np.testing.assert_allclose(grad, slope, rtol=1e-12)


def test_f_and_grad_f_at_the_wall_nodes():
    """Linear f = 0.3 + 0.04 x (dx = 0.5). The wall node's central difference uses the mirror
    ghost f[-1] = f[0]: 0.04 / 2. Between the centres 0.25 and 0.75 grad f interpolates
    0.02 -> 0.04; between the wall and the first centre f and grad f are held constant."""
    f = _sampled(lambda x, y: 0.3 + 0.04 * x + 0 * y)
    value, grad = _interp(f, [0.45, 4.1])  # t = 0.4 between centres 0 and 1
    assert value == pytest.approx(0.3 + 0.04 * 0.45, rel=1e-14)
    assert grad[0] == pytest.approx(0.6 * 0.02 + 0.4 * 0.04, rel=1e-13)
    value, grad = _interp(f, [0.1, 4.1])  # beyond the first centre
    assert value == pytest.approx(0.3 + 0.04 * 0.25, rel=1e-14)
    assert grad[0] == pytest.approx(0.02, rel=1e-13)
    value, grad = _interp(f, [9.9, 4.1])  # beyond the last centre, 9.75
    assert value == pytest.approx(0.3 + 0.04 * 9.75, rel=1e-14)
    assert grad[0] == pytest.approx(0.02, rel=1e-13)


# --- eq 2.1: haptotaxis, phi(f), the pair force -------------------------------------------


def test_haptotaxis_alone_is_minus_a2_grad_f():
    """a1 = 0 (no active motion): dx/dt = -a2 grad f = -0.7 (0.03, -0.05)."""
    f = _sampled(lambda x, y: 0.2 + 0.03 * x - 0.05 * y)
    v = _velocity([[4.3, 3.9]], [[1.0, 2.0]], f, a1=0.0)
    np.testing.assert_allclose(v[0], [-0.7 * 0.03, 0.7 * 0.05], rtol=1e-12)


def test_haptotaxis_plus_phi_of_the_interpolated_f():
    """dx/dt = phi(f(x)) qhat - a2 grad f, f(x) = 0.2 + 0.03 x - 0.05 y exactly."""
    f = _sampled(lambda x, y: 0.2 + 0.03 * x - 0.05 * y)
    x, q = np.array([4.3, 3.9]), np.array([3.0, -4.0])
    phi = 3.0 * np.exp(-4 * (0.2 + 0.03 * 4.3 - 0.05 * 3.9))
    v = _velocity([x], [q], f)
    np.testing.assert_allclose(v[0], phi * q / 5.0 - 0.7 * np.array([0.03, -0.05]), rtol=1e-13)


@pytest.mark.parametrize("f0", [0.0, 0.3, 0.85])
def test_phi_is_a1_exp_minus_4f(f0):
    """Uniform f = f0 (grad f = 0), one cell: |dx/dt| = a1 exp(-4 f0) = 3 exp(-4 f0), along qhat."""
    v = _velocity([[5.0, 4.0]], [[0.6, -0.8]], _uniform(f0))
    np.testing.assert_allclose(v[0], 3.0 * np.exp(-4 * f0) * np.array([0.6, -0.8]), rtol=1e-14)


# radii 2, 3, 4, 6; F_rep 5, F_att 1.5
G1_VALUES = [
    (0.0, -5.0),
    (1.0, -2.5),
    (1.5, -1.25),
    (2.0, 0.0),
    (2.5, 0.0),
    (3.0, 0.0),
    (3.5, 0.75),
    (4.0, 1.5),
    (5.0, 0.75),
    (5.5, 0.375),
    (6.0, 0.0),
    (9.0, 0.0),
]


@pytest.mark.parametrize(("r", "value"), G1_VALUES)
def test_g1_each_branch(r, value):
    """r < d_core: F_rep (r - d_core)/d_core; [d_core, d_neutral): 0; [d_neutral, d_adh):
    F_att (r - d_neutral)/(d_adh - d_neutral); [d_adh, d_reach): F_att (d_reach - r)/(d_reach - d_adh);
    beyond: 0."""
    assert g1(r, *RADII) == pytest.approx(value, rel=1e-15, abs=1e-15)


@pytest.mark.parametrize("radii", [RADII, (12.0, 18.0, 18.408, 22.008, 5.0, 1.0)])
def test_g1_continuous_at_the_breakpoints(radii):
    """Both one-sided limits agree at d_core (0), d_neutral (0), d_adh (F_att), d_reach (0);
    the slope of each branch bounds the jump over 2 delta."""
    delta = 1e-9
    slope = max(radii[4] / radii[0], radii[5] / (radii[2] - radii[1]), radii[5] / (radii[3] - radii[2]))
    for b, at in zip(radii[:4], (0.0, 0.0, radii[5], 0.0)):
        below, above = g1(b - delta, *radii), g1(b + delta, *radii)
        assert abs(below - at) <= slope * delta * 1.001 and abs(above - at) <= slope * delta * 1.001


@pytest.mark.parametrize(("r", "value"), [v for v in G1_VALUES if 0 < v[0] < 9])
def test_pair_force_is_phi_g1_along_the_unit_vector(r, value):
    """Two cells at distance r along (0.6, 0.8), uniform f = 0.2:
    v_0 = phi (qhat_0 + g1(r) e), v_1 = phi (qhat_1 - g1(r) e), phi = 3 exp(-0.8)."""
    e = np.array([0.6, 0.8])
    x = np.array([[3.0, 2.0], [3.0, 2.0] + r * e])
    q = np.array([[0.0, 2.0], [-1.0, 0.0]])
    phi = 3.0 * np.exp(-0.8)
    v = _velocity(x, q, _uniform(0.2))
    np.testing.assert_allclose(v[0], phi * (np.array([0.0, 1.0]) + value * e), rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(v[1], phi * (np.array([-1.0, 0.0]) - value * e), rtol=1e-13, atol=1e-14)


def test_pair_forces_add_over_neighbours():
    """Cell 0 at (2, 2); cell 1 at distance 1 along +x (g1 = -2.5), cell 2 at distance 5 along +y
    (g1 = 0.75), no polarity: v_0 = phi (-2.5 (1, 0) + 0.75 (0, 1)), phi = 3 exp(-2)."""
    x = np.array([[2.0, 2.0], [3.0, 2.0], [2.0, 7.0]])
    v = _velocity(x, np.zeros((3, 2)), _uniform(0.5))
    np.testing.assert_allclose(v[0], 3.0 * np.exp(-2.0) * np.array([-2.5, 0.75]), rtol=1e-13)


# --- eq 2.7 / step 3: chemotaxis, alignment, relaxation, noise -----------------------------


def test_chemotaxis_one_step_of_q_is_dt_a3_grad_c_at_the_old_position():
    """M_q = 0, a4 = 0, no noise; the cell moves (a1 = 3), c is a Gaussian:
    q^{n+1} - q^n = dt a3 grad c(x^n) = 0.01 * 1.3 * (-2 k (x^n - centre) c(x^n))."""
    vprm = np.array([50.0, 0.05, 6.0, 3.0])
    x0, q0 = np.array([4.0, 5.0]), np.array([1.0, 0.5])
    x, q, _, _ = _step(x0, q0, _uniform(0.0), dt=0.01, vegf=(VEGF_GAUSSIAN, vprm), M_q=0.0, a4=0.0)
    c = 50.0 * np.exp(-0.05 * ((4 - 6) ** 2 + (5 - 3) ** 2))
    grad_c = -2 * 0.05 * (x0 - [6.0, 3.0]) * c
    np.testing.assert_allclose(q[0] - q0, 0.01 * 1.3 * grad_c, rtol=1e-12)
    assert np.linalg.norm(x[0] - x0) > 0.01  # the cell moved: grad c at x^{n+1} would differ


def test_alignment_one_step_of_q_is_a4_times_the_displacement():
    """M_q = 0, c = 0, no noise, uniform f = 0.25, away from the walls:
    x^{n+1} - x^n = dt phi qhat and q^{n+1} - q^n = a4 (x^{n+1} - x^n) = 0.4 * 0.01 * 3 e^{-1} qhat."""
    x0, q0 = np.array([4.0, 5.0]), np.array([3.0, 4.0])
    x, q, _, _ = _step(x0, q0, _uniform(0.25), dt=0.01, M_q=0.0)
    step = 0.01 * 3.0 * np.exp(-1.0) * np.array([0.6, 0.8])
    np.testing.assert_allclose(x[0] - x0, step, rtol=1e-12)
    np.testing.assert_allclose(q[0] - q0, 0.4 * step, rtol=1e-12)


@pytest.mark.parametrize("q0", [[1.0, 2.0], [0.3, -0.4], [-1.5, 1.2]])
def test_polarity_relaxation_one_step(q0):
    """a3 = a4 = 0 (no VEGF), no noise: q^{n+1} = q^n (1 + dt M_q (q0^2 - |q^n|^2)), q0 = 2, M_q = 0.6."""
    q0 = np.array(q0)
    _, q, _, _ = _step([5.0, 4.0], q0, _uniform(0.5), dt=0.01, a4=0.0)
    np.testing.assert_allclose(q[0], q0 * (1 + 0.01 * 0.6 * (4.0 - q0 @ q0)), rtol=1e-14)


def test_noise_enters_q_as_dt_times_the_new_zeta():
    """zeta^n = decay zeta^{n-1} + scale xi = 0.9 (0.2, -0.1) + 0.05 (1.5, 2); the q increment
    is dt zeta^n (zeta^n, not zeta^{n-1}); a1 = 0, M_q = 0, a4 = 0, c = 0."""
    zeta, xi = np.array([0.2, -0.1]), np.array([1.5, 2.0])
    q0 = np.array([1.0, 1.0])
    _, q, z, _ = _step(
        [5.0, 4.0], q0, _uniform(0.5), dt=0.01, zeta=zeta, xi=xi, decay=0.9, scale=0.05, a1=0.0, M_q=0.0, a4=0.0
    )
    expected = 0.9 * zeta + 0.05 * xi
    np.testing.assert_allclose(z[0], expected, rtol=1e-15)
    np.testing.assert_allclose(q[0] - q0, 0.01 * expected, rtol=1e-12)


def test_position_step_is_dt_times_the_velocity_at_the_old_state():
    """x^{n+1} = x^n + dt v(x^n, q^n, f^n), with a pair force, haptotaxis and phi all on."""
    f = _sampled(lambda x, y: 0.2 + 0.03 * x - 0.05 * y)
    x0 = np.array([[4.0, 4.0], [5.0, 4.0]])
    q0 = np.array([[1.0, 0.0], [0.0, 1.0]])
    v_expected = _velocity(x0, q0, f)
    x, _, _, v = _step(x0, q0, f, dt=0.01)
    np.testing.assert_array_equal(v, v_expected)
    np.testing.assert_allclose(x, x0 + 0.01 * v_expected, rtol=1e-15)
