"""The compiled field kernels against plain numpy and py-pde references."""

import numpy as np
import pde
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from angio_sweep.model import cg, kernel_h
from angio_sweep.model import field_kernels as fk
from angio_sweep.model.cells import CellSystem, GridGeometry, NoiseSource, as3d, h_cutoff_radius
from angio_sweep.model.compiled import THREADED_MIN_POINTS
from angio_sweep.model.field_kernels import (
    FieldStep,
    check_band,
    check_band_at,
    check_band_at_serial,
    field_summary,
    full_rate,
    semi_implicit_step,
)
from angio_sweep.model.params import default_params
from angio_sweep.model.pde import FibronectinPDE, make_state
from angio_sweep.model.solvers import _StaticSupport

GRIDS = {
    1: ([[0.0, 10.0]], [40]),
    2: ([[0.0, 8.0], [-4.0, 4.0]], [24, 20]),
    3: ([[0.0, 4.0], [0.0, 3.0], [0.0, 2.0]], [10, 8, 6]),
}


def _random_state(rng, dim):
    domain, shape = GRIDS[dim]
    grid = pde.CartesianGrid(domain, shape)
    f = 0.5 + 0.4 * rng.standard_normal(shape)
    h = rng.uniform(0.1, 2.0, shape)
    return grid, f, h


@pytest.mark.parametrize("order", [2, 4])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_numpy_compiled_and_kernel_rates_agree(rng, dim, order):
    """py-pde's numpy rate (order 2: py-pde's Laplacian; 4: a numpy stencil), its compiled rate and the kernel's."""
    grid, f, h = _random_state(rng, dim)
    eq = FibronectinPDE(D=0.7, M=1.3, mu=5.0, space_order=order)
    state = make_state(grid, f, h)
    numpy_rate = eq.evolution_rate(state).data
    compiled = eq.make_pde_rhs(state, backend="numba")(state.data, 0.0)
    np.testing.assert_allclose(compiled, numpy_rate, rtol=1e-12, atol=1e-12 * np.abs(numpy_rate).max())
    assert np.all(compiled[1] == 0)  # H has no rate of its own
    g = GridGeometry.from_bounds(domain := GRIDS[dim][0], GRIDS[dim][1])
    out = np.zeros_like(as3d(f))
    full_rate(as3d(f), as3d(h), g.shape, g.inv_dx2, 0.7, 1.3, 5.0, np.zeros_like(out), out, order)
    np.testing.assert_allclose(out.reshape(f.shape), numpy_rate[0], rtol=1e-12, atol=1e-12 * np.abs(numpy_rate).max())
    del domain


def _axis_laplacian(n, order):
    """1-D Neumann Laplacian (times dx^2): the stencil applied to the field continued evenly across both walls.

    E extends n values by g = order / 2 mirror ghosts a side (ghost -1 - k = point k), S applies
    (1, -2, 1) or (-1, 16, -30, 16, -1) / 12 on the extended values: L = S E.
    """
    g = order // 2
    stencil = np.array([1.0, -2.0, 1.0]) if order == 2 else np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / 12.0
    ext = np.zeros((n + 2 * g, n))
    for e in range(n + 2 * g):
        i = e - g
        ext[e, -1 - i if i < 0 else (2 * n - 1 - i if i >= n else i)] = 1.0
    apply = np.zeros((n, n + 2 * g))
    for i in range(n):
        apply[i, i : i + 2 * g + 1] = stencil
    return apply @ ext


def _laplacian_matrix(shape, dx, order=2):
    """Neumann (cell-centred reflection) Laplacian of ``order`` as a sparse matrix, by Kronecker sums."""
    ops = []
    for n, d in zip(shape, dx):
        if order == 2:
            main = -2.0 * np.ones(n)
            main[0] = main[-1] = -1.0
            ops.append(sp.diags([np.ones(n - 1), main, np.ones(n - 1)], [-1, 0, 1]) / d**2)
        else:
            ops.append(sp.csr_matrix(_axis_laplacian(n, order)) / d**2)
    total = None
    for a, op in enumerate(ops):
        term = 1
        for b, n in enumerate(shape):
            term = sp.kron(term, op if a == b else sp.identity(n), format="csr")
        total = term if total is None else total + term
    return total.tocsr()


@pytest.mark.parametrize("order", [2, 4])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_semi_implicit_step_solves_eq_3_4(rng, dim, order):
    """One step equals a direct sparse solve of (I + dt H (M D L^2 + mu)) f1 = f0 + dt H M L w'(f0)."""
    grid, f0, h = _random_state(rng, dim)
    h[h < 0.4] = 0.0  # part of the grid off the support: f must stay there
    domain, shape = GRIDS[dim]
    g = GridGeometry.from_bounds(domain, shape)
    D, M, mu, dt = 0.8, 1.0, 3.0, 0.002
    L = _laplacian_matrix(shape, g.dx[:dim], order)
    on = (h > 0).ravel()
    w = 2 * f0 * (f0 - 1) * (2 * f0 - 1)
    H = sp.diags(h.ravel())
    A = sp.identity(f0.size) + dt * H @ (M * D * (L @ L) + mu * sp.identity(f0.size))
    rhs = f0.ravel() + dt * H @ (M * (L @ w.ravel()))
    # off the support the rows are identities, so the direct solve restricts itself
    expected = spla.spsolve(A.tocsc(), rhs)
    support = _StaticSupport(g.size, order)
    f = as3d(f0.copy())
    support.refresh(as3d(h), g)
    its = semi_implicit_step(f, as3d(h), support, FieldStep(g.shape, g.inv_dx2, D, M, mu, dt, 0.0, 1e-13, 5000))
    assert its > 0
    got = f.ravel()
    np.testing.assert_allclose(got[~on], f0.ravel()[~on], rtol=0, atol=0)
    # CG stops at a relative residual of 1e-13; the solution error is at most cond(A) times that
    assert np.abs(got - expected).max() < 1e-9


@pytest.mark.threads
def test_threaded_cg_matches_serial(rng):
    """On an implicit set past THREADED_MIN_POINTS the threaded CG gives the serial step to rounding."""
    shape = [160, 140]
    assert shape[0] * shape[1] * 0.8 > THREADED_MIN_POINTS
    domain = [[0.0, 16.0], [0.0, 14.0]]
    g = GridGeometry.from_bounds(domain, shape)
    f0 = 0.5 + 0.4 * rng.standard_normal(shape)
    h = rng.uniform(0.1, 2.0, shape)
    h[:, :20] = 0.0  # an edge off the support
    support = _StaticSupport(g.size)
    support.refresh(as3d(h), g)
    D, M, mu, dt, rtol = 1.0, 1.0, 10.0, 0.002, 1e-10
    results = {}
    for threaded in (False, True):
        f = as3d(f0.copy())
        report = {}
        its = semi_implicit_step(
            f, as3d(h), support, FieldStep(g.shape, g.inv_dx2, D, M, mu, dt, 0.0, rtol, 5000, threaded), report=report
        )
        results[threaded] = (its, f.copy(), report)
    (its_s, f_s, report_s), (its_t, f_t, report_t) = results[False], results[True]
    assert "threads" not in report_s and report_t["threads"] >= 1
    assert its_s > 10 and abs(its_t - its_s) <= 1
    # both solves stop at a relative residual rtol, so each is within cond(A) rtol |d| of the exact
    # increment d; cond(A) <= lambda_max / lambda_min from Gershgorin: (1/H + dt mu + dt M D rho^2) over
    # (1/H + dt mu), rho = 4 sum 1/dx^2 the Laplacian's spectral radius
    on = h > 0
    rho = 4.0 * g.inv_dx2[:2].sum()
    cond = (1 / h[on].min() + dt * mu + dt * M * D * rho**2) / (1 / h[on].max() + dt * mu)
    d_s = (f_s - as3d(f0)).ravel()
    assert np.linalg.norm(f_t.ravel() - f_s.ravel()) <= 2 * cond * rtol * np.linalg.norm(d_s)


@pytest.mark.parametrize("order", [2, 4])
def test_explicit_region_is_explicit_euler(rng, order):
    """With every point below h_explicit the step is exactly f + dt H R(f) (the PDE class's numpy rate)."""
    grid, f0, h = _random_state(rng, 2)
    domain, shape = GRIDS[2]
    g = GridGeometry.from_bounds(domain, shape)
    h *= 1e-3
    h[3:9, 4:8] = 0.0  # off the support: the restricted rate must not read it as updated
    eq = FibronectinPDE(D=1.0, M=1.0, mu=2.0, space_order=order)
    expected = f0 + 1e-3 * eq.evolution_rate(make_state(grid, f0, h)).data[0]
    support = _StaticSupport(g.size, order)
    f = as3d(f0.copy())
    support.refresh(as3d(h), g)
    its = semi_implicit_step(
        f, as3d(h), support, FieldStep(g.shape, g.inv_dx2, 1.0, 1.0, 2.0, 1e-3, np.inf, 1e-12, 100)
    )
    assert its == 0
    np.testing.assert_allclose(f.reshape(shape), expected, rtol=0, atol=1e-13)


def _still_cells(x, params, g, domain, rng, h_tol, **options) -> CellSystem:
    """Cells at ``x`` with polarity 1 in every component, reflecting walls, dt = 0.002, no VEGF: for H alone."""
    n, dim = x.shape
    noise = NoiseSource("paper", 0.0, 0.1, 0.002, rng, (n, dim))
    return CellSystem(
        x, np.ones((n, dim)), params, g, domain, 0, np.zeros(1), "reflect", 0.002, noise, h_tol, **options
    )


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_truncated_h_within_its_bound(rng, dim):
    domain, shape = GRIDS[dim]
    g = GridGeometry.from_bounds(domain, shape)
    params = default_params() | {"a5": 0.3}
    n = 5
    lo = np.array([a[0] for a in domain])
    hi = np.array([a[1] for a in domain])
    x = lo + (hi - lo) * rng.uniform(0.2, 0.8, (n, dim))
    h_tol = 1e-6
    cells = _still_cells(x, params, g, domain, rng, h_tol)
    h = np.zeros(tuple(g.shape))
    cells.update_h(h)
    axes = [lo[a] + (np.arange(shape[a]) + 0.5) * g.dx[a] for a in range(dim)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    full = sum(np.exp(-np.linalg.norm(mesh - xi, axis=-1) / 0.3) for xi in x)
    diff = np.abs(h.reshape(shape) - full)
    assert diff.max() <= h_tol
    assert cells.radius == pytest.approx(h_cutoff_radius(0.3, n, h_tol))
    # moving the cells updates H everywhere, including where it must fall back to 0
    cells.x[:] = lo + 0.1 * (hi - lo)
    cells.update_h(h)
    full = sum(np.exp(-np.linalg.norm(mesh - xi, axis=-1) / 0.3) for xi in cells.x)
    assert np.abs(h.reshape(shape) - full).max() <= h_tol


@pytest.mark.threads
@pytest.mark.parametrize("dim", [2, 3])
def test_threaded_h_matches_serial_and_the_full_sum(rng, dim):
    """H recomputed on the threads (each thread every n-th row) is the serial pass's H to rounding,
    after the build and after the cells have moved; a row left out or added twice would be seen
    against the full sum."""
    domain, shape = ([[0.0, 12.0], [0.0, 10.0]], [180, 150]) if dim == 2 else ([[0.0, 4.0]] * 3, [40, 40, 40])
    g = GridGeometry.from_bounds(domain, shape)
    lo, hi = np.array([a[0] for a in domain]), np.array([a[1] for a in domain])
    n, a5, h_tol = 12, 0.3, 1e-6
    x = lo + (hi - lo) * rng.uniform(0.1, 0.9, (n, dim))
    cells = _still_cells(x, default_params() | {"a5": a5}, g, domain, rng, h_tol, support_margin=0.3)
    built = np.zeros(tuple(g.shape))
    cells.update_h(built)
    assert cells.n_support >= THREADED_MIN_POINTS  # large enough for the threaded pass
    axes = [lo[a] + (np.arange(shape[a]) + 0.5) * g.dx[a] for a in range(dim)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    # fastmath may round each term's exp and sqrt differently in the two compiled copies: a few ulps
    # of each of the n terms
    rounding = 8 * n * np.finfo(float).eps
    for moved in (0.0, 0.25):
        cells.x[:] = x + moved * rng.uniform(-1, 1, (n, dim)) / np.sqrt(dim)  # within the margin
        h = {}
        for threaded in (False, True):
            h[threaded] = built.copy()
            kernel_h.refresh_h(
                cells.x, g.lo, g.dx, g.shape, a5, cells.radius, h[threaded], cells.n_support, cells.coords, threaded
            )
        np.testing.assert_allclose(h[True], h[False], rtol=rounding, atol=0)
        if moved == 0.0:
            np.testing.assert_allclose(h[True], built, rtol=rounding, atol=0)
        full = sum(np.exp(-np.linalg.norm(mesh - xi, axis=-1) / a5) for xi in cells.x)
        assert np.abs(h[True].reshape(shape) - full).max() <= h_tol


@pytest.mark.threads
def test_threaded_explicit_part_matches_serial(rng):
    """The explicit part's threaded copy gives the serial one's numbers exactly: every pass is pointwise."""
    shape = [160, 140]
    g = GridGeometry.from_bounds([[0.0, 16.0], [0.0, 14.0]], shape)
    h = rng.uniform(0.1, 2.0, shape)
    h[:, :20] = 0.0
    support = _StaticSupport(g.size)
    support.refresh(as3d(h), g)
    assert support.n_support >= THREADED_MIN_POINTS
    f0 = 0.5 + 0.4 * rng.standard_normal(shape)
    forcing = as3d(rng.standard_normal(shape))
    out = {}
    for name, part in (("serial", fk._explicit_part), ("threaded", fk._explicit_part_threaded)):
        f = as3d(f0.copy())
        b, inv_h, delta, implicit, n_implicit = part(
            f,
            as3d(h),
            support.n_support,
            support.n_ring,
            support.n_halo,
            support.nb,
            support.coords,
            g.inv_dx2,
            1.0,
            1.0,
            10.0,
            0.002,
            1.0,
            forcing,
        )
        out[name] = (f, b, inv_h, delta, implicit[:n_implicit])
    assert 0 < len(out["serial"][4]) < support.n_support  # both an explicit and an implicit set
    for a, b in zip(out["serial"], out["threaded"]):
        np.testing.assert_array_equal(a, b)


def test_threaded_pointwise_passes_match_serial(rng):
    """The band check, the implicit increment and the guess history: threaded copies give the serial results.

    The band check is a min reduction on the threads: it must still name the first bad point in support order.
    """
    shape = (160, 140)
    g = GridGeometry.from_bounds([[0.0, 16.0], [0.0, 14.0]], list(shape))
    h = rng.uniform(0.1, 2.0, shape)
    support = _StaticSupport(g.size)
    support.refresh(as3d(h), g)
    n, coords = support.n_support, support.coords
    assert n >= THREADED_MIN_POINTS
    f = as3d(rng.uniform(0.0, 1.0, shape))
    for bad_points in ([], [(3, 7)], [(150, 2), (3, 7), (90, 90)]):
        g3 = f.copy()
        for i, j in bad_points:
            g3[i, j, 0] = np.nan if i == 90 else 1.5
        got = [check_band_at(g3, coords, n, 0.0, 1.0, threaded) for threaded in (False, True)]
        expected = check_band_at_serial(g3, coords, n, 0.0, 1.0)
        first = min(
            (int(np.flatnonzero((coords[:n, 0] == i) & (coords[:n, 1] == j))[0]) for i, j in bad_points), default=None
        )
        assert expected == (-1 if first is None else int(coords[first, 0] * shape[1] + coords[first, 1]))
        assert got == [expected, expected]
    delta = rng.standard_normal(support.n_halo)
    implicit = rng.permutation(n)[: n // 2].astype(np.int64)
    results = []
    for add, store in (
        (fk._add_implicit_increment, cg._store_history),
        (fk._add_implicit_increment_threaded, cg._store_history_threaded),
    ):
        f1, plane = f.copy(), f.ravel().copy()
        add(f1, delta, implicit, implicit.size, coords)
        store(delta, support.support, n, plane)
        results.append((f1, plane))
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])


def test_field_summary_and_band_check():
    shape = (6, 5)
    g = GridGeometry.from_bounds([[0, 3], [0, 2.5]], list(shape))
    f = np.linspace(0, 1, 30).reshape(shape)
    mass, energy, fmin, fmax, finite = field_summary(as3d(f), g.shape, g.inv_dx2, 2.0, g.cell_volume)
    dv = 0.25
    grad = (np.diff(f, axis=0) ** 2).sum() / 0.5**2 + (np.diff(f, axis=1) ** 2).sum() / 0.5**2
    assert mass == pytest.approx(f.sum() * dv)
    assert energy == pytest.approx(((f**2 * (1 - f) ** 2).sum() + 0.5 * 2.0 * grad) * dv)
    assert (fmin, fmax, finite) == (0.0, 1.0, True)
    assert check_band(as3d(f), -0.5, 1.5) == -1
    f[2, 3] = np.nan
    assert check_band(as3d(f), -0.5, 1.5) == 2 * 5 + 3
    f[2, 3] = 1.6
    assert check_band(as3d(f), -0.5, 1.5) == 2 * 5 + 3


@pytest.mark.parametrize("shape", [(7, 5), (4, 4), (4, 6, 5), (9,)])
def test_fourth_order_energy_is_the_quadratic_form(rng, shape):
    """Order 4: energy = (sum w(f) - D/2 f . L f) dV, the functional whose gradient is dV (w'(f) - D L f)."""
    dim = len(shape)
    domain = [[0.0, 0.6 * n] for n in shape]
    g = GridGeometry.from_bounds(domain, list(shape))
    f = rng.uniform(0, 1, shape)
    L = _laplacian_matrix(shape, g.dx[:dim], 4)
    mass, energy, *_ = field_summary(as3d(f), g.shape, g.inv_dx2, 2.0, g.cell_volume, 4)
    fv = f.ravel()
    assert mass == pytest.approx(fv.sum() * g.cell_volume, rel=1e-13)
    expected = ((fv**2 * (1 - fv) ** 2).sum() - 0.5 * 2.0 * fv @ (L @ fv)) * g.cell_volume
    assert energy == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("shape", [(9,), (4,), (5,), (7, 4), (4, 5, 6)])
def test_fourth_order_operator_entries(shape):
    """The fourth-order L is symmetric, negative semi-definite and within its spectral radius; the stencil
    helpers give (L^2)'s diagonal and the Gershgorin sum sum_r |L_pr| sum_q |L_rq| of the dense matrix.

    Axes of 4 and 5 points have every row within two points of a wall.
    """
    from angio_sweep.model import bilaplacian, stencil

    dim = len(shape)
    g = GridGeometry.from_bounds([[0.0, 0.5 * n + a] for a, n in enumerate(shape)], list(shape))
    L = _laplacian_matrix(shape, g.dx[:dim], 4).toarray()
    assert np.abs(L - L.T).max() <= 1e-12 * np.abs(L).max()
    eig = np.linalg.eigvalsh(L)
    assert eig.max() <= 1e-10 * np.abs(eig).max()
    assert -eig.min() <= stencil.spectral_radius(g.inv_dx2, 4) * (1 + 1e-12)
    L2 = L @ L
    gersh = np.abs(L) @ np.abs(L).sum(axis=1)
    for p, idx in enumerate(np.ndindex(*shape)):
        i, j, k = (tuple(idx) + (0, 0))[:3]
        assert bilaplacian.bilaplace4_diagonal_at(i, j, k, g.shape, g.inv_dx2) == pytest.approx(L2[p, p], rel=1e-12)
        got = bilaplacian.bilaplace4_abs_rowsum_at(i, j, k, g.shape, g.inv_dx2)
        assert got == pytest.approx(gersh[p], rel=1e-12)
        assert got >= np.abs(L2[p]).sum() * (1 - 1e-12)


_CACHE_SCRIPT = """
import numpy as np
from angio_sweep.model.cells import GridGeometry, as3d
from angio_sweep.model.field_kernels import FieldStep, semi_implicit_step
from angio_sweep.model.solvers import _StaticSupport
rng = np.random.default_rng(0)
g = GridGeometry.from_bounds([[0.0, 16.0], [0.0, 14.0]], [160, 140])
h = rng.uniform(0.1, 2.0, (160, 140))
support = _StaticSupport(g.size)
support.refresh(as3d(h), g)
for threaded in (None, False, True):  # None: the default argument, another specialization
    f = as3d(0.5 + 0.1 * rng.standard_normal((160, 140)))
    extra = () if threaded is None else (threaded,)
    its = semi_implicit_step(f, as3d(h), support, FieldStep(g.shape, g.inv_dx2, 1.0, 1.0, 10.0, 0.002, 0.0, 1e-8, 5000,
                                                            *extra))
    assert its > 0
"""


@pytest.mark.slow
def test_cached_kernels_reload_in_a_new_process(tmp_path):
    """Compile into an empty numba cache, then load it in a second process: both exit cleanly.

    Guards against numba's cache crashing on reload (it segfaulted when a cached
    jitted function called a parallel one after two specializations were cached).
    """
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    for attempt in ("cold", "warm"):
        done = subprocess.run(
            [sys.executable, "-c", _CACHE_SCRIPT], env=env, capture_output=True, text=True, timeout=600
        )
        assert done.returncode == 0, f"{attempt} run: exit {done.returncode}\n{done.stderr[-2000:]}"


# the plain-Python functions of the kernel modules: entry points that pick a compiled copy, and
# set-up on scipy; everything else there must be compiled
PYTHON_LEVEL = {
    "angio_sweep.model.field_kernels": {"semi_implicit_step", "check_band_at"},
    "angio_sweep.model.kernel_h": {"refresh_h"},
    "angio_sweep.model.multigrid": {"_coarser", "fine_matrix", "_gershgorin", "build_hierarchy"},
    "angio_sweep.model.cell_kernels": {"step_arrays"},
    "angio_sweep.model.stencil": {"order_of", "spectral_radius", "stencil_width"},
    "angio_sweep.model.bilaplacian": set(),
    "angio_sweep.model.implicit_system": set(),
    "angio_sweep.model.vcycle": set(),
    "angio_sweep.model.cg": set(),
}


def test_every_kernel_is_compiled():
    """A kernel that loses its decorator gives the same numbers, only 100x slower: no other test sees it."""
    import importlib
    import inspect

    for module_name, python_level in PYTHON_LEVEL.items():
        module = importlib.import_module(module_name)
        plain = {
            name
            for name, obj in vars(module).items()
            if inspect.isfunction(obj) and obj.__module__ == module_name and not name.endswith("_source")
        }
        assert plain == python_level, (module_name, plain - python_level)


@pytest.mark.parametrize("order", [2, 4])
def test_the_explicit_bound_uses_the_stencils_spectral_radius(order):
    """``model.settings`` restates the spectral radius (it must not import numba): it is the stencil's."""
    from angio_sweep.model import stencil
    from angio_sweep.model.settings import explicit_h_limit

    dx, dt, D, M, mu = np.array([0.2, 0.3]), 0.002, 1.0, 1.0, 10.0
    rho = stencil.spectral_radius(1.0 / dx**2, order)
    assert explicit_h_limit(dx, dt, D, M, mu, order=order) == pytest.approx(
        2.0 / (dt * (M * D * rho**2 + 2.0 * M * rho + mu)), rel=1e-14
    )
