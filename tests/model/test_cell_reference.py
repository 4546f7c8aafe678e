"""The compiled cell kernels and NoiseSource against the numpy reference, on random states.

Random (seeded) fields, cells, parameters, noise and VEGF; every boundary kind;
d = 1, 2, 3. Agreement is required at round-off level (rtol 1e-12).
"""

import numpy as np
import pytest

from angio_sweep.model import cell_reference as ref
from angio_sweep.model.cell_kernels import (
    BOUNDARY_CODES,
    CELL_PARAM_ORDER,
    VEGF_GAUSSIAN,
    VEGF_LINEAR,
    VEGF_NONE,
    cell_step,
    cell_velocity,
    g1,
    interpolate_field,
    keep_in_domain,
    vegf_at,
)
from angio_sweep.model.cells import CellSystem, GridGeometry, NoiseSource, as3d

RTOL = 1e-12
SHAPES = {1: (9,), 2: (7, 6), 3: (5, 4, 6)}


def _close(actual, expected, rtol=RTOL):
    scale = max(1.0, float(np.max(np.abs(expected)))) if np.size(expected) else 1.0
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * scale)


def _geometry(dim, shape=None):
    shape = shape or SHAPES[dim]
    domain = [(0.0, 10.0), (-4.0, 5.0), (2.0, 8.0)][:dim]
    return GridGeometry.from_bounds(domain, shape), domain


def _random_params(rng):
    d_core = rng.uniform(1.5, 3.0)
    prm = {
        "a1": rng.uniform(1, 10),
        "a2": rng.uniform(0.2, 2),
        "a3": rng.uniform(0.2, 2),
        "a4": rng.uniform(0.05, 0.5),
        "M_q": rng.uniform(0.1, 2),
        "q0": rng.uniform(1, 5),
        "d_core": d_core,
        "d_neutral": 1.5 * d_core,
        "d_adh": 1.7 * d_core,
        "d_reach": 2.0 * d_core,
        "F_rep": rng.uniform(1, 6),
        "F_att": rng.uniform(0.5, 2),
    }
    return prm, np.array([prm[k] for k in CELL_PARAM_ORDER])


def _random_vegf(rng, kind, dim):
    if kind == VEGF_LINEAR:
        return rng.normal(size=1 + dim) * 10
    if kind == VEGF_GAUSSIAN:
        return np.r_[rng.uniform(10, 100), rng.uniform(0.01, 0.2), rng.uniform(0, 5, dim)]
    return np.zeros(1)


@pytest.mark.parametrize("kind", [VEGF_NONE, VEGF_LINEAR, VEGF_GAUSSIAN])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_vegf_at(rng, kind, dim):
    vprm = _random_vegf(rng, kind, dim)
    pts = rng.uniform(-5, 10, (20, dim))
    c_ref, g_ref = ref.vegf(pts, kind, vprm)
    grad = np.empty(dim)
    for p, c, g in zip(pts, c_ref, g_ref):
        assert vegf_at(p, kind, vprm, grad) == pytest.approx(c, rel=RTOL, abs=1e-300)
        _close(grad, g)


def test_g1(rng):
    prm, _ = _random_params(rng)
    radii = [prm[k] for k in ("d_core", "d_neutral", "d_adh", "d_reach", "F_rep", "F_att")]
    r = np.r_[0.0, rng.uniform(0, 2.5 * prm["d_reach"], 400), radii[:4]]
    expected = ref.g1(r, *radii)
    np.testing.assert_allclose([g1(v, *radii) for v in r], expected, rtol=RTOL, atol=1e-14)


@pytest.mark.parametrize("shape", [(9,), (7, 6), (5, 4, 6), (6, 1), (1, 5), (4, 1, 3)])
def test_interpolate_field_on_random_fields(rng, shape):
    dim = len(shape)
    geo, domain = _geometry(dim, shape)
    f = rng.uniform(0, 1, shape)
    # inside, near the walls (beyond the outermost centres) and outside the domain
    pts = np.column_stack([rng.uniform(lo - 1, hi + 1, 60) for lo, hi in domain])
    v_ref, g_ref = ref.interpolate(f, geo.lo, geo.dx, pts)
    grad = np.empty(dim)
    for p, v, g in zip(pts, v_ref, g_ref):
        assert interpolate_field(as3d(f), geo.shape, geo.lo, geo.dx, p, grad) == pytest.approx(v, rel=RTOL)
        _close(grad, g)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_cell_velocity_on_random_states(rng, dim):
    geo, domain = _geometry(dim)
    prm, arr = _random_params(rng)
    f = rng.uniform(0, 1, SHAPES[dim])
    x = np.column_stack([rng.uniform(lo, hi, 9) for lo, hi in domain])
    x[1] = x[0]  # coincident pair: skipped
    q = rng.normal(size=x.shape)
    q[2] = 0.0  # no polarity: qhat = 0
    out = np.empty_like(x)
    cell_velocity(x, q, as3d(f), geo.shape, geo.lo, geo.dx, arr, out)
    _close(out, ref.velocity(x, q, f, geo.lo, geo.dx, prm))
    # the pair terms are exercised in several branches of g1
    r = np.linalg.norm(x[:, None] - x[None], axis=-1)
    assert np.sum(r < prm["d_core"]) > len(x) and np.any((r > prm["d_neutral"]) & (r < prm["d_reach"]))


@pytest.mark.parametrize("boundary", ["reflect", "clamp", "none"])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_keep_in_domain(rng, dim, boundary):
    _, domain = _geometry(dim)
    lo, hi = np.array(domain).T
    x = np.column_stack([rng.uniform(a - 20, b + 20, 50) for a, b in domain])
    expected = ref.walls(x, lo, hi, boundary)
    keep_in_domain(x, lo, hi, BOUNDARY_CODES[boundary])
    np.testing.assert_array_equal(x, expected)


@pytest.mark.parametrize("boundary", ["reflect", "clamp", "none"])
@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("vkind", [VEGF_NONE, VEGF_LINEAR, VEGF_GAUSSIAN])
def test_cell_step_on_random_states(rng, dim, boundary, vkind):
    """Many steps with noise on and a nonuniform f; cells start near the walls and hit them."""
    geo, domain = _geometry(dim)
    lo, hi = np.array(domain).T
    prm, arr = _random_params(rng)
    vprm = _random_vegf(rng, vkind, dim)
    f = rng.uniform(0, 1, SHAPES[dim])
    n = 7
    x = np.column_stack([rng.uniform(a, b, n) for a, b in domain])
    x[:3, 0] = lo[0] + rng.uniform(0, 0.05, 3)
    x[3, -1] = hi[-1] - 0.01
    q = rng.normal(size=x.shape) * 3
    q[:3, 0] = -10.0  # heading into the low-x wall
    zeta = rng.normal(size=x.shape)
    dt, decay, scale = 0.01, rng.uniform(0.5, 1), rng.uniform(0.1, 1)
    xk, qk, zk, vk = x.copy(), q.copy(), zeta.copy(), np.empty_like(x)
    outside = 0
    for _ in range(15):
        xi = rng.normal(size=x.shape)
        unconstrained = x + dt * ref.velocity(x, q, f, geo.lo, geo.dx, prm)
        outside += np.sum((unconstrained < lo) | (unconstrained > hi))
        x, q, zeta, v = ref.step(
            x, q, zeta, xi, f, geo.lo, geo.dx, lo, hi, prm, vkind, vprm, boundary, dt, decay, scale
        )
        cell_step(
            xk,
            qk,
            zk,
            xi,
            as3d(f),
            geo.shape,
            geo.lo,
            geo.dx,
            lo,
            hi,
            arr,
            vkind,
            vprm,
            BOUNDARY_CODES[boundary],
            dt,
            decay,
            scale,
            vk,
        )
        _close(vk, v)
        _close(xk, x)
        _close(qk, q)
        _close(zk, zeta)
    assert outside > 0  # the walls were reached


@pytest.mark.parametrize("kind", ["paper", "ou"])
@pytest.mark.parametrize("dt", [0.0005, 0.002])
def test_noise_source_against_reference_path(kind, dt):
    shape, n_steps, amp, alpha = (6, 2), 30, 0.7, 0.3
    noise = NoiseSource(kind, amp, alpha, dt, np.random.default_rng(5), shape)
    zeta = np.zeros(shape)
    got = []
    for _ in range(n_steps):
        zeta = noise.decay * zeta + noise.scale * noise.draw()  # exactly what cell_step does with them
        got.append(zeta)
    expected = ref.noise_path(kind, amp, alpha, dt, n_steps, np.random.default_rng(5), shape)
    np.testing.assert_allclose(got, expected, rtol=1e-11, atol=1e-13)


def test_cell_system_step_passes_its_state_to_the_kernel(rng):
    """CellSystem.step (the caller) against the reference: argument order, noise, parameters."""
    dim = 2
    geo, domain = _geometry(dim)
    lo, hi = np.array(domain).T
    prm, _ = _random_params(rng)
    params = {**prm, "a5": 0.1, "d_neutral_factor": 1.5, "d_adh_factor": 1.7, "d_reach_factor": 2.0}
    vprm = _random_vegf(rng, VEGF_GAUSSIAN, dim)
    x = np.column_stack([rng.uniform(a, b, 5) for a, b in domain])
    x[0, 0] = lo[0] + 0.01
    q = rng.normal(size=x.shape)
    q[0, 0] = -20.0
    dt, alpha, amp = 0.002, 0.2, 0.8
    noise = NoiseSource("paper", amp, alpha, dt, np.random.default_rng(9), x.shape)
    cells = CellSystem(x, q, params, geo, domain, VEGF_GAUSSIAN, vprm, "reflect", dt, noise, 1e-12, stencil=False)
    f = rng.uniform(0, 1, SHAPES[dim])
    normals = np.random.default_rng(9)
    zeta = np.zeros_like(x)
    for _ in range(5):
        cells.step(as3d(f))
        xi = normals.standard_normal(x.shape)
        x, q, zeta, v = ref.step(
            x,
            q,
            zeta,
            xi,
            f,
            geo.lo,
            geo.dx,
            lo,
            hi,
            prm,
            "gaussian",
            vprm,
            "reflect",
            dt,
            1 - alpha,
            amp * np.sqrt(dt),
        )
        _close(cells.x, x)
        _close(cells.q, q)
        _close(cells.zeta, zeta)
        _close(cells.velocity, v)
    _close(cells.velocity_at(as3d(f)), ref.velocity(x, q, f, geo.lo, geo.dx, prm))
