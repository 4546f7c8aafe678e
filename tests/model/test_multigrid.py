"""The multigrid-preconditioned CG and CG's predicted initial guess against direct solves and Jacobi-CG."""

import numba as nb
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from test_field_kernels import GRIDS, _laplacian_matrix

from angio_sweep.config.steppers import SemiImplicitStepper
from angio_sweep.model import field_kernels as fk
from angio_sweep.model import implicit_system, vcycle
from angio_sweep.model.cells import GridGeometry, as3d
from angio_sweep.model.cg import GUESS_DEPTH, NO_HISTORY, GuessHistory
from angio_sweep.model.compiled import THREADED_MIN_POINTS
from angio_sweep.model.field_kernels import FieldStep, semi_implicit_step
from angio_sweep.model.multigrid import MultigridPreconditioner, build_hierarchy
from angio_sweep.model.settings import explicit_h_limit
from angio_sweep.model.solvers import _StaticSupport
from angio_sweep.model.stencil import spectral_radius

EMPTY = np.zeros((0, 0, 0))
D, M, MU, DT = 1.0, 1.0, 10.0, 0.002


def _cell_like_h(g, shape, centres, a5):
    """H = sum exp(-r/a5) within 3 of each centre: a small implicit core in a wide explicit support."""
    axes = [g.lo[a] + (np.arange(shape[a]) + 0.5) * g.dx[a] for a in range(len(shape))]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    h = np.zeros(shape)
    for c in centres:
        r = np.linalg.norm(mesh - np.asarray(c), axis=-1)
        h += np.where(r < 3.0, np.exp(-r / a5), 0.0)
    return h


def _step(f0, h, g, h_explicit, rtol, preconditioner=None, threaded=False, history=NO_HISTORY, report=None, order=2):
    support = _StaticSupport(g.size, order)
    support.refresh(as3d(h), g)
    f = as3d(f0.copy())
    step = FieldStep(g.shape, g.inv_dx2, D, M, MU, DT, h_explicit, rtol, 5000, threaded, preconditioner)
    its = semi_implicit_step(f, as3d(h), support, step, history, report=report)
    return its, f.reshape(f0.shape)


def _cond_bound(h, h_explicit, g, dim, order=2):
    """lambda_max / lambda_min of the implicit system by Gershgorin (as test_threaded_cg_matches_serial)."""
    on = h > h_explicit
    rho = spectral_radius(g.inv_dx2[:dim], order)
    return (1 / h[on].min() + DT * MU + DT * M * D * rho**2) / (1 / h[on].max() + DT * MU)


def _direct(f0, h, g, h_explicit, order=2):
    """The step by a sparse direct solve: explicit Euler where 0 < H <= h_explicit, eq. 3.4 elsewhere."""
    dim = f0.ndim
    L = _laplacian_matrix(f0.shape, g.dx[:dim], order)
    fv, hv = f0.ravel(), h.ravel()
    w = 2 * fv * (fv - 1) * (2 * fv - 1)
    rate = M * (L @ (w - D * (L @ fv))) - MU * fv
    d = np.where((hv > 0) & (hv <= h_explicit), DT * hv * rate, 0.0)
    imp = np.flatnonzero(hv > h_explicit)
    LI = L[:, imp]
    A = sp.diags(1.0 / hv[imp] + DT * MU) + DT * M * D * (LI.T @ LI)
    rhs = DT * rate[imp] - DT * M * D * (L @ (L @ d))[imp]
    d[imp] = spla.spsolve(A.tocsc(), rhs)
    return (fv + d).reshape(f0.shape), d


def _scene(rng, dim, order=2):
    if dim == 2:
        domain, shape = [[0.0, 10.0], [0.0, 9.0]], [200, 180]
        centres = [(3.0, 3.0), (7.0, 5.2), (2.0, 8.0), (0.3, 4.0)]  # one at a wall
        a5 = 0.1
    else:
        domain, shape = GRIDS[dim]
        centres = [tuple(0.5 * (lo + hi) for lo, hi in domain), tuple(lo + 0.3 for lo, _ in domain)]
        a5 = 1.0
    g = GridGeometry.from_bounds(domain, shape)
    h = _cell_like_h(g, shape, centres, a5)
    f0 = 0.8 + 0.1 * rng.standard_normal(shape)
    h_explicit = 0.5 * explicit_h_limit(g.dx[:dim], DT, D, M, MU, order=order) if dim == 2 else 0.05
    return g, h, f0, h_explicit


@pytest.mark.parametrize("order", [2, 4])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_multigrid_step_matches_direct_solve(rng, dim, order):
    g, h, f0, h_explicit = _scene(rng, dim, order)
    expected, d = _direct(f0, h, g, h_explicit, order)
    mg = MultigridPreconditioner(min_points=1)
    report = {}
    rtol = 1e-12
    its, got = _step(f0, h, g, h_explicit, rtol, mg, report=report, order=order)
    assert report["preconditioner"] == "multigrid" and mg.levels >= 2
    assert 0 < its < 60
    # CG stops at relative residual rtol: the error is at most cond(A) rtol |d| (Gershgorin cond bound)
    bound = _cond_bound(h, h_explicit, g, dim, order) * rtol * np.linalg.norm(d)
    assert np.linalg.norm(got - expected) <= 2 * bound + 1e-15


@pytest.mark.parametrize("order", [2, 4])
def test_multigrid_needs_far_fewer_iterations_and_agrees_with_jacobi(rng, order):
    g, h, f0, h_explicit = _scene(rng, 2, order)
    rtol = 1e-10
    its_j, f_j = _step(f0, h, g, h_explicit, rtol, order=order)
    its_m, f_m = _step(f0, h, g, h_explicit, rtol, MultigridPreconditioner(min_points=1), order=order)
    assert its_m * 10 < its_j
    d = np.linalg.norm((f_j - f0).ravel())
    assert np.linalg.norm(f_m - f_j) <= 2 * _cond_bound(h, h_explicit, g, 2, order) * rtol * d


def test_stale_hierarchy_is_still_a_valid_preconditioner(rng):
    """Coarse levels built for cells elsewhere (another implicit set, another H): same answer, more iterations."""
    g, h, f0, h_explicit = _scene(rng, 2)
    shape = list(f0.shape)
    moved = _cell_like_h(g, shape, [(3.3, 2.8), (7.0, 5.6), (2.2, 7.7), (0.3, 4.4)], 0.1)
    mg = MultigridPreconditioner(min_points=1, rebuild_every=10**6, max_orphans=1.0)
    _step(f0, moved, g, h_explicit, 1e-8, mg)  # builds the hierarchy on the moved cells
    assert mg.builds == 1
    rtol = 1e-11
    its, got = _step(f0, h, g, h_explicit, rtol, mg)
    assert mg.builds == 1  # reused, stale
    expected, d = _direct(f0, h, g, h_explicit)
    assert np.linalg.norm(got - expected) <= 2 * _cond_bound(h, h_explicit, g, 2) * rtol * np.linalg.norm(d)
    assert its < 200


@pytest.mark.threads
def test_threaded_multigrid_matches_serial(rng):
    shape = [200, 180]
    g = GridGeometry.from_bounds([[0.0, 10.0], [0.0, 9.0]], shape)
    h = _cell_like_h(g, shape, [(2.0 + 2.0 * i, 2.0 + 2.5 * j) for i in range(4) for j in range(3)], 0.3)
    f0 = 0.8 + 0.1 * rng.standard_normal(shape)
    h_explicit = 0.5 * explicit_h_limit(g.dx[:2], DT, D, M, MU)
    assert (h > h_explicit).sum() >= THREADED_MIN_POINTS
    rtol = 1e-10
    out = {}
    for threaded in (False, True):
        report = {}
        out[threaded] = _step(f0, h, g, h_explicit, rtol, MultigridPreconditioner(), threaded, report=report)
        assert report["preconditioner"] == "multigrid"
        assert ("threads" in report) == threaded
    (its_s, f_s), (its_t, f_t) = out[False], out[True]
    assert abs(its_s - its_t) <= 1
    d = np.linalg.norm((f_s - f0).ravel())
    assert np.linalg.norm(f_t - f_s) <= 2 * _cond_bound(h, h_explicit, g, 2) * rtol * d


def test_small_implicit_sets_fall_back_to_jacobi(rng):
    g, h, f0, h_explicit = _scene(rng, 2)
    report = {}
    mg = MultigridPreconditioner(min_points=10**7)
    its, got = _step(f0, h, g, h_explicit, 1e-10, mg, report=report)
    assert report["preconditioner"] == "jacobi" and mg.builds == 0
    its_j, f_j = _step(f0, h, g, h_explicit, 1e-10)
    assert its == its_j and np.array_equal(got, f_j)


# earlier increments, newest first, as multiples of this step's: "extrapolated" (2 d^n - d^{n-1}) and
# "three-step" (d^n + d^{n-1} - d^{n-2}) predict it exactly, "previous" (d^n) does not
_HISTORIES = {"previous": [0.9], "extrapolated": [0.9, 0.8], "three-step": [0.9, 0.6, 0.5]}


@pytest.mark.parametrize("preconditioner", [None, "multigrid"])
def test_predicted_guess_gives_the_same_step(rng, preconditioner):
    """Starting CG from a prediction of the increments changes the iterate only within the stopping tolerance."""
    g, h, f0, h_explicit = _scene(rng, 2)
    rtol = 1e-10
    _, d_exact = _direct(f0, h, g, h_explicit)
    results = {}
    for name, multiples in _HISTORIES.items():
        assert len(multiples) == GUESS_DEPTH[name]
        history = GuessHistory(len(multiples), f0.size)
        history.planes[:] = [a * d_exact.ravel() for a in multiples]  # order: newest first
        pc = MultigridPreconditioner(min_points=1) if preconditioner else None
        results[name] = _step(f0, h, g, h_explicit, rtol, pc, history=history)
    bound = 2 * _cond_bound(h, h_explicit, g, 2) * rtol * np.linalg.norm(d_exact)
    for name in ("extrapolated", "three-step"):
        assert np.linalg.norm(results[name][1] - results["previous"][1]) <= bound
        # an exact prediction: CG starts at the answer
        assert results[name][0] <= results["previous"][0]


def test_every_configurable_guess_is_a_predictor():
    """The experiment file's ``cg_initial_guess`` values are exactly the solver's predictors."""
    import typing

    field = SemiImplicitStepper.model_fields["cg_initial_guess"]
    assert set(typing.get_args(field.annotation)) == set(GUESS_DEPTH)
    assert field.default in GUESS_DEPTH


def test_history_keeps_every_increment_of_the_support(rng):
    """After a step the history holds f1 - f0 on the whole support, explicit points too, the older steps shifted down.

    A point that crosses the edge of the implicit set every step (a cell bouncing on a wall) then still gets a
    guess from the step before, not from the last step it was implicit.
    """
    g, h, f0, h_explicit = _scene(rng, 2)
    on_support, implicit = h.ravel() > 0, h.ravel() > h_explicit
    assert (on_support & ~implicit).any() and implicit.any()
    history = GuessHistory(3, f0.size)
    older = rng.standard_normal((3, f0.size))  # newest first
    history.planes[:] = older
    its, f1 = _step(f0, h, g, h_explicit, 1e-10, history=history)
    increment = (f1 - f0).ravel()
    by_step = history.planes[history.order]  # newest first
    # f1 = f0 + d rounds: (f0 + d) - f0 is d to within an ulp of f (about 1e-16 here, |f| < 2)
    np.testing.assert_allclose(by_step[0, on_support], increment[on_support], rtol=0, atol=4.5e-16)
    np.testing.assert_array_equal(by_step[1:], older[:2])  # the older steps, one place down
    np.testing.assert_array_equal(by_step[0, ~on_support], older[2, ~on_support])  # off the support: untouched


@nb.njit
def _vcycle_columns(
    hier, delta, b, implicit, n_implicit, support, n_halo, nbr, coords, shape, inv_dx2, inv_h, coef_l2, coef_id, lam0
):
    nbl, n_local, compact, rhs, inv_diag, diag_id, bnorm2 = implicit_system._system(
        delta, b, implicit, n_implicit, n_halo, nbr, coords, shape, inv_dx2, inv_h, coef_l2, coef_id
    )
    p0_idx = np.empty((n_implicit, 8), np.int64)
    p0_val = np.empty((n_implicit, 8))
    vcycle.fine_prolongation(implicit, coords, n_implicit, shape, hier.shape1, hier.level1_map, p0_idx, p0_val)
    n_coarse = hier.row_off[hier.n_levels]
    work = (
        np.empty(n_implicit),
        np.zeros(n_local + 1),
        np.empty(n_implicit),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.empty(max(n_implicit, n_coarse)),
    )
    fine = (np.zeros(n_local + 1), nbl, n_local, n_implicit, inv_dx2, diag_id, coef_l2, inv_diag, lam0)
    out = np.empty((n_implicit, n_implicit))
    e = np.zeros(n_implicit)
    z = np.empty(n_implicit)
    for c in range(n_implicit):
        e[:] = 0.0
        e[c] = 1.0
        vcycle._vcycle(e, z, hier, fine, p0_idx, p0_val, work)
        out[:, c] = z
    return out


@pytest.mark.parametrize("order", [2, 4])
def test_vcycle_is_symmetric_positive_definite(rng, order):
    """B (one V-cycle as an operator) is SPD, also with coarse levels from other cells: CG's requirement."""
    domain, shape = [[0.0, 4.0], [0.0, 3.6]], [48, 40]
    g = GridGeometry.from_bounds(domain, shape)
    h = _cell_like_h(g, shape, [(2.0, 1.8)], 0.4)
    other = _cell_like_h(g, shape, [(2.3, 1.5)], 0.3)
    f0 = 0.8 + 0.1 * rng.standard_normal(shape)
    h_explicit = 0.05
    support = _StaticSupport(g.size, order)
    support.refresh(as3d(h), g)
    b, inv_h, delta, implicit, n_implicit = fk._explicit_part(
        as3d(f0),
        as3d(h),
        support.n_support,
        support.n_ring,
        support.n_halo,
        support.nb,
        support.coords,
        g.inv_dx2,
        D,
        M,
        MU,
        DT,
        h_explicit,
        EMPTY,
    )
    coef_l2, coef_id = DT * M * D, DT * MU
    for source in (h, other):  # a current and a stale hierarchy
        sel = np.flatnonzero(source.ravel() > h_explicit)
        coords = np.column_stack(np.unravel_index(sel, shape) + (np.zeros(sel.size, np.int64),)).astype(np.int64)
        hier, _ = build_hierarchy(
            coords,
            1.0 / source.ravel()[sel] + coef_id,
            g.shape,
            g.inv_dx2,
            coef_l2,
            degree=2,
            coarsest_max=20,
            order=order,
        )
        assert hier is not None and hier.n_levels >= 2
        lam0 = 4.0  # an upper bound of D^-1 A (Gershgorin gives <= 3.2 in 2-D, <= 3.75 for order 4)
        B = _vcycle_columns(
            hier,
            delta,
            b,
            implicit,
            n_implicit,
            support.support,
            support.n_halo,
            support.nb,
            support.coords,
            g.shape,
            g.inv_dx2,
            inv_h,
            coef_l2,
            coef_id,
            lam0,
        )
        assert np.abs(B - B.T).max() <= 1e-12 * np.abs(B).max()
        assert np.linalg.eigvalsh(0.5 * (B + B.T)).min() > 0


def test_auto_preconditioner_is_jacobi_below_its_threshold_and_multigrid_above(monkeypatch):
    """'auto' is exactly one of the two solvers, chosen by the implicit set's size, and says which."""
    import json

    from angio_sweep.api import resolve_scene
    from angio_sweep.model import solvers
    from angio_sweep.simulation.simulate import run

    def once(preconditioner):
        config = resolve_scene(
            "tumour",
            grid={"shape": [192, 192]},
            time={"t_end": 0.02},
            params={"noise": 0.0, "mu": 10.0, "M": 1.0},
            stepper={"name": "semi-implicit", "explicit_safety": 0.0, "preconditioner": preconditioner},
        )
        ds = run(config)
        assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
        return ds.f.values, json.loads(ds.attrs["solver_info"])

    f_jac, _ = once("jacobi")
    f_mg, info_mg = once("multigrid")
    f_auto, info = once("auto")  # implicit sets of a few thousand points: below AUTO_MG_MIN_POINTS
    assert info["preconditioner"] == "auto" and info["mg_steps"] == 0
    np.testing.assert_array_equal(f_auto, f_jac)
    monkeypatch.setattr(solvers, "AUTO_MG_MIN_POINTS", 1024)  # multigrid's own floor
    f_auto, info = once("auto")
    assert info["mg_steps"] == info_mg["mg_steps"] > 0 and info["mg_min_points"] == 1024
    np.testing.assert_array_equal(f_auto, f_mg)
    rtol = SemiImplicitStepper().cg_rtol
    assert np.abs(f_mg - f_jac).max() < 0.1 * rtol  # both solve to cg_rtol (the relative residual) in 10 steps


def test_the_hierarchy_is_rebuilt_by_age_orphans_and_operator_and_kept_otherwise(monkeypatch):
    """The staleness rule alone (the build replaced by a stand-in that records its inputs): a hierarchy is built
    at the first call, then kept until ``rebuild_every`` calls, more than ``max_orphans`` of the implicit points
    without a coarse parent, or another operator (coefficients, shape, spacing, order); under ``min_points``
    implicit points there is none (Jacobi)."""
    from angio_sweep.model import multigrid

    built = []

    def fake_build(coords, diag, shape, inv_dx2, coef_l2, degree, order):
        built.append(
            {"coords": coords.copy(), "diag": diag.copy(), "coef_l2": coef_l2, "degree": degree, "order": order}
        )
        return multigrid.Hierarchy(len(built), *([None] * 18)), None

    clock = iter(np.arange(1000) * 0.25)  # each build takes a quarter of a second on this clock
    monkeypatch.setattr(multigrid, "build_hierarchy", fake_build)
    monkeypatch.setattr(multigrid, "time", type("clock", (), {"perf_counter": staticmethod(lambda: next(clock))}))
    implicit = np.array([4, 2, 0, 1, 3])
    coords = np.arange(10.0).reshape(5, 2)
    inv_h = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    mg = MultigridPreconditioner(rebuild_every=3, max_orphans=0.25, degree=2, min_points=4)

    def call(n=4, coef_id=0.5, shape=(8, 8), inv_dx2=(1.0, 4.0), coef_l2=2.0, order=2):
        return mg.hierarchy(implicit, n, coords, inv_h, coef_id, shape, inv_dx2, coef_l2, order)

    assert call(n=3) is None  # under min_points: nothing built, nothing counted
    assert (mg.builds, mg.levels, mg.build_time) == (0, 0, 0.0)
    first = call()
    assert (mg.builds, first.n_levels, mg.levels, mg.build_time) == (1, 1, 2, 0.25)
    assert built[0]["order"] == 2  # of the call's operator
    # the implicit points' coordinates and diagonal (1/h + the identity's coefficient), the options passed on
    np.testing.assert_array_equal(built[0]["coords"], coords[[4, 2, 0, 1]])
    np.testing.assert_array_equal(built[0]["diag"], [5.5, 3.5, 1.5, 2.5])
    assert (built[0]["coef_l2"], built[0]["degree"]) == (2.0, 2)
    assert call() is first and call() is first and mg.builds == 1  # three calls on one hierarchy
    assert call() is not first and mg.builds == 2  # the fourth: rebuilt by age
    mg.observe(4, 1, 10)  # 1 of 4 orphans: not more than 25 %
    assert call().n_levels == 2
    mg.observe(8, 3, 10)  # 3 of 8: more than 25 %, rebuilt at the next call
    assert call().n_levels == 3
    assert mg.build_time == 3 * 0.25
    mg.hierarchy(implicit, 4, coords, inv_h, 0.5, (8, 8), (1.0, 4.0), 2.0)  # no order given: 2, the same operator
    assert mg.builds == 3
    for change in ({"coef_id": 0.6}, {"coef_l2": 2.5}, {"shape": (8, 9)}, {"inv_dx2": (4.0, 1.0)}, {"order": 4}):
        before = mg.builds
        call(**change)
        assert mg.builds == before + 1, change
        call(**change)
        assert mg.builds == before + 1, change  # the same operator again: kept


def test_the_preconditioners_defaults_are_a_hundred_steps_one_percent_orphans_and_1024_points(monkeypatch):
    from angio_sweep.model import multigrid

    monkeypatch.setattr(multigrid, "build_hierarchy", lambda *a, **k: (multigrid.Hierarchy(1, *([None] * 18)), None))
    mg = MultigridPreconditioner()
    assert (mg.rebuild_every, mg.max_orphans, mg.degree, mg.min_points) == (100, 0.01, 1, 1024)
    n = 1024
    args = (np.arange(n), n, np.zeros((n, 2)), np.ones(n), 0.0, (64, 64), (1.0, 1.0), 1.0)
    assert mg.hierarchy(np.arange(n), n - 1, *args[2:]) is None
    mg.hierarchy(*args)
    mg.observe(1000, 10, 5)  # 1 % of the points orphaned: kept
    for _ in range(99):
        mg.hierarchy(*args)
    assert mg.builds == 1
    mg.hierarchy(*args)
    assert mg.builds == 2  # the 101st call: rebuilt by age
    mg.observe(1000, 11, 5)  # 1.1 %: rebuilt at the next call
    mg.hierarchy(*args)
    assert mg.builds == 3
    assert 0 < mg.build_time < 60  # the builds' own time in seconds (a stand-in here: microseconds)


def test_a_build_that_finds_no_coarse_level_counts_none(monkeypatch):
    """build_hierarchy gives None when the implicit set has no coarser level worth a V-cycle: Jacobi, 0 levels."""
    from angio_sweep.model import multigrid

    monkeypatch.setattr(multigrid, "build_hierarchy", lambda *a, **k: (None, None))
    mg = MultigridPreconditioner(min_points=1)
    assert mg.hierarchy(np.arange(2), 2, np.zeros((2, 2)), np.ones(2), 0.0, (4, 4), (1.0, 1.0), 1.0) is None
    assert (mg.builds, mg.levels) == (1, 0)
