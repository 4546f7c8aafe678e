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
