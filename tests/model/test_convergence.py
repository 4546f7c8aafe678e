"""Manufactured solutions with a space-varying H: the observed orders of eq. 3.4.

The scheme is first order in time (backward Euler on the linear part, forward on
w') and second order in space (5-point Laplacian on a cell-centred grid with
reflection boundaries). Slopes are fitted on log-log data and asserted within
+-0.2 of the theory.
"""

import numpy as np
import pytest

from angio_sweep.model.cells import as3d
from angio_sweep.model.pde import FibronectinPDE
from angio_sweep.model.settings import explicit_h_limit
from angio_sweep.model.solvers import SemiImplicitSolver
from angio_sweep.model.verification import Manufactured, solve_field


def _solve(mms, n, dt, t_end, discrete, explicit_safety=0.0):
    grid = mms.grid(n)
    eq = FibronectinPDE(D=mms.D, M=mms.M, mu=mms.mu)
    solver = SemiImplicitSolver(
        eq, rtol=1e-13, explicit_safety=explicit_safety, forcing=lambda t: as3d(mms.source(grid, t, discrete=discrete))
    )
    f, _ = solve_field(grid, mms.f(grid, 0.0), mms.h(grid), eq, solver, t_end, dt)
    return np.sqrt(np.mean((f - mms.f(grid, t_end)) ** 2))


@pytest.mark.parametrize(("explicit_safety", "peaked"), [(0.0, False), (0.5, True)])
def test_first_order_in_time(explicit_safety, peaked):
    """Forcing built with the discrete operator: the semi-discrete system is solved exactly in space.

    The peaked H puts part of the grid below the explicit limit at every dt, so
    the explicit/implicit split of the production stepper is what is measured.
    """
    mms = Manufactured(peaked=peaked)
    dts = [0.02, 0.01, 0.005, 0.0025]
    if peaked:
        h = mms.h(mms.grid(16))
        for dt in (dts[0], dts[-1]):
            limit = explicit_safety * explicit_h_limit([0.25, 0.25], dt, mms.D, mms.M, mms.mu)
            assert 0.2 < np.mean(h <= limit) < 0.9
    errors = [_solve(mms, 16, dt, 0.4, discrete=True, explicit_safety=explicit_safety) for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert abs(slope - 1.0) < 0.2, (errors, slope)


def test_second_order_in_space():
    mms = Manufactured()
    ns = [8, 16, 32]
    # dt small enough that the O(dt) error is far below the O(dx^2) one on the finest grid
    errors = [_solve(mms, n, 2e-5, 0.01, discrete=False) for n in ns]
    slope = np.polyfit(np.log([4.0 / n for n in ns]), np.log(errors), 1)[0]
    assert abs(slope - 2.0) < 0.2, (errors, slope)


@pytest.mark.parametrize("M", [1.0, 0.0])
def test_default_h_tol_is_negligible_beside_the_time_error(M):
    """The default ``h_tol`` (which cuts H off at a5 ln(N / h_tol) from each cell) must leave the answer unchanged.

    The tumour scene coupled to the cells (128 x 128, dt = 0.002, to t = 2), with the PDE (M = 1) and the
    ODE model (M = 0, the pointwise-exact update): the change from H cut off at h_tol 1e-14 must be 10^3
    times below the time error (the change when dt is doubled), in f and in the cells. Measured: 6e-6 and
    2e-6 of it (M = 1), 6e-7 and 1.2e-4 (M = 0); h_tol 1e-4 fails it (3e-2 and 3e-3 of it). At 256 x 256
    to t = 30 (M = 1) the default moves f by 8.7e-8 at most and the cells by 8.2e-8, against a time error
    of 2.4e-2 and 1.5e-2 (README, "The resolved run").
    """
    from angio_sweep.api import run_scene
    from angio_sweep.config.steppers import DEFAULT_H_TOL

    stepper = "semi-implicit" if M else "pointwise-exact"

    def run(dt, h_tol):
        ds = run_scene(
            "tumour",
            grid={"shape": [128, 128]},
            time={"t_end": 2.0, "dt": dt},
            params={"noise": 0.0, "M": M},
            stepper={"name": stepper, "h_tol": h_tol},
        )
        return ds.f.isel(time=-1).values, ds.position.isel(cell_time=-1).values

    f_tight, x_tight = run(0.002, 1e-14)
    f_half, x_half = run(0.004, 1e-14)
    f_default, x_default = run(0.002, DEFAULT_H_TOL)
    rms = lambda a, b: np.sqrt(np.mean((a - b) ** 2))  # noqa: E731
    time_error = rms(f_half, f_tight), rms(x_half, x_tight)
    cutoff_error = rms(f_default, f_tight), rms(x_default, x_tight)
    assert all(c < 1e-3 * t for c, t in zip(cutoff_error, time_error)), (cutoff_error, time_error)


@pytest.mark.parametrize(("preconditioner", "explicit_safety"), [("jacobi", 0.5), ("multigrid", 0.0)])
def test_default_cg_tolerance_is_negligible_beside_the_time_error(preconditioner, explicit_safety):
    """The default ``cg_rtol`` and initial guess must leave the first-order scheme's answer unchanged.

    The tumour scene coupled to the cells (128 x 128, dt = 0.002, to t = 2): the default solve's change
    from a solve at rtol 1e-12 must be 10^3 times below the time error (the change when dt is doubled),
    in f and in the cells (measured at 0.5.0: 2.5e-8 and 6.6e-7 of it with Jacobi, 5.8e-6 and 2.6e-5 with multigrid;
    at rtol 1e-5 the multigrid case's cells reach 4.8e-4, which is why the default stays 1e-6; with Jacobi, rtol 1e-2
    fails). At 1000 x 1000 to t = 30 rtol 1e-5 moves f by 3.5e-7 against a time error of 6.5e-3 (README).
    ``explicit_safety = 0`` makes the implicit set large
    enough for the multigrid V-cycle (at 128 x 128 the production split leaves under 1024 points).
    """
    import json

    from angio_sweep.api import run_scene

    def run(dt, **stepper):
        ds = run_scene(
            "tumour",
            grid={"shape": [128, 128]},
            time={"t_end": 2.0, "dt": dt},
            params={"noise": 0.0},
            stepper={
                "name": "semi-implicit",
                "preconditioner": preconditioner,
                "explicit_safety": explicit_safety,
                **stepper,
            },
        )
        if preconditioner == "multigrid":
            assert json.loads(ds.attrs["solver_info"])["mg_steps"] > 0
        return ds.f.isel(time=-1).values, ds.position.isel(cell_time=-1).values

    tight = {"cg_rtol": 1e-12, "cg_initial_guess": "previous"}
    f_tight, x_tight = run(0.002, **tight)
    f_half, x_half = run(0.004, **tight)
    f_default, x_default = run(0.002)
    rms = lambda a, b: np.sqrt(np.mean((a - b) ** 2))  # noqa: E731
    time_error = rms(f_half, f_tight), rms(x_half, x_tight)
    solve_error = rms(f_default, f_tight), rms(x_default, x_tight)
    assert all(s < 1e-3 * t for s, t in zip(solve_error, time_error)), (solve_error, time_error)


def _operator_error(mms, n, order):
    """Max error of the discrete rate H R_h(f_e) against the continuous H R(f_e) (the operator alone)."""
    from angio_sweep.model.verification import discrete_rate

    grid = mms.grid(n)
    fe = mms.f(grid, 0.0)
    h = mms.h(grid)
    exact = mms.rate(grid, 0.0)
    return np.abs(discrete_rate(fe, h, grid.discretization, mms.D, mms.M, mms.mu, order) - exact).max()


@pytest.mark.parametrize("order", [2, 4])
def test_operator_alone_converges_at_its_order(order):
    """H (M L(w'(f) - D L f) - mu f) with L of order 2 or 4 on a smooth Neumann-compatible f (mirror ghosts
    keep the order up to the walls: f, w'(f) and the chemical potential have zero odd derivatives there)."""
    mms = Manufactured()
    ns = [8, 16, 32, 64]
    errors = [_operator_error(mms, n, order) for n in ns]
    slope = np.polyfit(np.log([4.0 / n for n in ns]), np.log(errors), 1)[0]
    assert abs(slope - order) < 0.2, (errors, slope)


def _held_steady_error(order, n, moving):
    """Max error at t = 0.4 of the coupled step on a steady manufactured f_e, H from a prescribed cell.

    The cell (a5 = 0.4, so that H is a smooth bump plus its cusp) moves on a prescribed circle (``moving``) or is
    held still; the source S = -H R(f_e) (continuous R, H at the step's new time) makes f_e the exact solution
    whatever H does, so the error is the grid's alone: no time error (the scheme's steady states are the
    discrete ones at any dt). The support is the cut-off region of the cell, with the production
    explicit/implicit split (explicit_safety 0.5).
    """
    from angio_sweep.model.cells import CellSystem, GridGeometry, NoiseSource
    from angio_sweep.model.params import default_params
    from angio_sweep.model.pde import make_state

    mms = Manufactured(mu=1.0)
    grid = mms.grid(n)
    domain = [[0.0, mms.lx], [0.0, mms.ly]]
    g = GridGeometry.from_bounds(domain, [n, n])
    rng = np.random.default_rng(0)
    cells = CellSystem(
        np.array([[2.0, 1.5]]),
        np.ones((1, 2)),
        default_params() | {"a5": 0.4},
        g,
        domain,
        0,
        np.zeros(1),
        "reflect",
        0.01,
        NoiseSource("paper", 0.0, 0.1, 0.01, rng, (1, 2)),
        1e-10,
        space_order=order,
    )
    eq = FibronectinPDE(D=mms.D, M=mms.M, mu=mms.mu, space_order=order)
    rate = mms.rate(grid, 0.0, with_h=False)
    state = make_state(grid, mms.f(grid, 0.0), 0.0)
    h3 = as3d(state.data[1])
    solver = SemiImplicitSolver(eq, cells=cells, rtol=1e-13, forcing=lambda t: -h3 * as3d(rate))
    dt, steps = 0.01, 40
    stepper = solver.make_stepper(state, dt)
    t = 0.0
    for _ in range(steps):
        if moving:
            cells.x[0] = [2.0 + 0.8 * np.cos(2 * t), 2.0 + 0.8 * np.sin(2 * t)]
        cells.update_h(h3)
        t = stepper(state, t, t + dt)
    assert solver.info["cg_iterations_total"] > 0
    return np.abs(state.data[0] - mms.f(grid, 0.0)).max()


@pytest.mark.parametrize("moving", [False, True])
@pytest.mark.parametrize("order", [2, 4])
def test_coupled_step_with_prescribed_cells_converges_at_its_order(order, moving):
    ns = [16, 32, 64]
    errors = [_held_steady_error(order, n, moving) for n in ns]
    slope = np.polyfit(np.log([4.0 / n for n in ns]), np.log(errors), 1)[0]
    assert abs(slope - order) < 0.25, (errors, slope)


@pytest.mark.slow
@pytest.mark.parametrize("order", [2, 4])
def test_held_cell_degraded_mass_converges_at_the_fields_order(order):
    """One cell held still (M = 1, mu = 10, D = 1, a5 = 0.1, t = 1.5, dt = 0.002): the degraded mass
    int (1 - f) on dx = 0.195 (256 x 256's spacing on the paper's domain), 0.098 and 0.049 against
    dx = 0.024 with the fourth-order field, with the cell on a node of the coarsest grid and at a corner of four.
    Measured: 3.80 %, 0.92 %, 0.23 % (order 2.01) with the 5-point field, 0.44 %, 0.020 %, 0.0020 % (order 3.89)
    with the fourth-order one (the cell off the nodes).

    The reference carries (1/2)^p of the finest grid's error, which lowers the last slope by
    log2(1 / (1 - 2^-p)) (0.4 for p = 2, 0.09 for p = 4): hence the bounds.
    """
    from angio_sweep.model.verification import held_cells_field

    side = 6.25  # 32 points at 256 x 256's spacing
    domain = [[0.0, side], [0.0, side]]
    dv = lambda n: (side / n) ** 2  # noqa: E731
    slopes = []
    for pos in ([16.5 * side / 32] * 2, [16.0 * side / 32] * 2):
        ref = held_cells_field(domain, (256, 256), [pos], 1.5, 0.002, 4)
        mass_ref = (1.0 - ref).sum() * dv(256)
        ns = [32, 64, 128]
        errors = [
            abs((1.0 - held_cells_field(domain, (n, n), [pos], 1.5, 0.002, order)).sum() * dv(n) - mass_ref) / mass_ref
            for n in ns
        ]
        slopes.append(np.polyfit(np.log([side / n for n in ns]), np.log(errors), 1)[0])
        if order == 4:
            assert errors[0] < 0.01, errors  # under 1 % at 256 x 256's spacing
    low = {2: 1.6, 4: 3.4}[order]
    assert all(low < s < order + 0.4 for s in slopes), slopes
