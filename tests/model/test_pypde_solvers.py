"""py-pde's Crank-Nicolson and Adams-Bashforth 2 through this project's stepper wrapper (``simulate.run``).

Both are second order in dt. With the cells held still (a1 = a2 = 0: zero
velocity) H is fixed and the field equation autonomous, so the field error of
``run`` at field dt = dt / substeps is that of the scheme alone. Halving the
field dt three times (substeps k, 2k, 4k within the same cell steps), the
Richardson ratio |u(h) - u(h/2)| / |u(h/2) - u(h/4)| of a scheme of order p is
2^p (1 + O(h)): asserted within 2^(p +- 0.25), which also excludes order 1
(ratio 2) by a wide margin.

Limits at H = 1 (``config.field_dt_limit``): Adams-Bashforth 2 is stable
below half explicit Euler's limit; the fixed-point iteration of py-pde's
Crank-Nicolson converges below Euler's own. A wide kernel (one cell, a5 = 4
on a 4 x 4 box) puts H near 1 on every point, so the bounds at H = 1 are
nearly the real ones: past them each run must fail cleanly (status failed, step, a reason
naming the solver and its limit, nothing non-finite written).

Slow: py-pde compiles a boundary operator for every run (about 5 s here even
with the numpy backend), so each test takes 20-55 s on this shared machine
(load average 15-19), though its runs are 8 x 8 and at most 150 steps. Measured
Richardson ratios: AB2 4.12, Crank-Nicolson 4.30 (py-pde's maxerror) and 4.001
(maxerror 1e-13).
"""

import numpy as np
import pytest

from angio_sweep.analysis.workprecision import failure_kind
from angio_sweep.api import resolve_scene
from angio_sweep.config.steppers import field_dt_limit
from angio_sweep.simulation.simulate import run

pytestmark = pytest.mark.slow

BOX = {"domain": [[0.0, 4.0], [0.0, 4.0]], "shape": [8, 8]}  # dx = 0.5
STILL = {"noise": 0.0, "a1": 0.0, "a2": 0.0}
CELLS = {"count": 2, "positions": [[1.3, 1.7], [2.6, 2.2]], "polarities": [[1.0, 0.0], [0.0, 1.0]]}
# one cell on a grid point, a5 = 4: 0.6 < H <= 1 on the whole box, so the bounds at H = 1 are nearly sharp
# (measured: AB2 completes 150 steps at 1.3 x its bound and fails at 1.6 x; CN's iteration fails at 1.3 x)
WIDE = {"a5": 4.0, "cells": {"count": 1, "positions": [[2.25, 2.25]], "polarities": [[1.0, 0.0]]}}


def _config(solver, dt, substeps, steps, a5, cells=CELLS, **stepper):
    return resolve_scene(
        "tumour",
        grid=BOX,
        cells=cells,
        params={**STILL, "a5": a5},
        time={"t_end": steps * dt, "dt": dt},
        output={"field_interval": steps * dt, "cell_interval": steps * dt},
        stepper={
            "name": "pypde",
            "solver": solver,
            "backend": "numpy",
            "substeps": substeps,
            "allow_unstable": True,
            **stepper,
        },
    )


def _run(*args, **kwargs):
    config = _config(*args, **kwargs)
    return config, run(config)


def _limit(config, solver):
    p = config.params
    return field_dt_limit(solver, config.grid.spacing, p.D, p.M, p.mu)


@pytest.mark.parametrize(
    ("solver", "stepper"),
    [
        ("adams-bashforth", {}),
        ("crank-nicolson", {}),  # py-pde's maxerror = 1e-4: it stops after one correction, i.e. Heun's method
        ("crank-nicolson", {"maxerror": 1e-13}),  # the iteration converged: the Crank-Nicolson step itself
    ],
    ids=["adams-bashforth", "crank-nicolson-default", "crank-nicolson-converged"],
)
def test_second_order_in_the_field_dt_with_cells_still(solver, stepper):
    finals = []
    for k in (8, 16, 32):  # two cell steps of 0.004: field dt 5e-4, 2.5e-4, 1.25e-4
        config, ds = _run(solver, 0.004, k, 2, a5=0.5, **stepper)
        assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
        finals.append(ds.f.isel(time=-1).values)
    assert config.time.dt / 8 < 0.6 * _limit(config, solver)  # every dt well inside the limit
    assert float(finals[0].min()) < 0.97  # the still cells did degrade f (to 0.948)
    np.testing.assert_array_equal(ds.position.isel(cell_time=0).values, ds.position.isel(cell_time=-1).values)
    coarse = np.abs(finals[0] - finals[1]).max()
    fine = np.abs(finals[1] - finals[2]).max()
    assert fine > 1e-11  # far above round-off: the ratio measures the scheme
    assert 2**1.75 < coarse / fine < 2**2.25, (coarse, fine, coarse / fine)


def _assert_clean_failure(ds, steps):
    assert ds.attrs["status"] == "failed"
    assert 0 < ds.attrs["failure_step"] <= steps
    for name, var in ds.data_vars.items():
        if np.issubdtype(var.dtype, np.floating):
            assert np.all(np.isfinite(var.values)), name


def test_adams_bashforth_is_stable_below_half_eulers_limit_and_fails_above_it():
    config = _config("adams-bashforth", 1e-3, 1, 1, **WIDE)
    euler, ab2 = _limit(config, "euler"), _limit(config, "adams-bashforth")
    assert ab2 == pytest.approx(euler / 2)
    steps = 150
    _, below = _run("adams-bashforth", float(f"{0.8 * ab2:.3g}"), 1, steps, **WIDE)
    assert below.attrs["status"] == "completed", below.attrs["failure_reason"]
    dt = float(f"{0.9 * euler:.3g}")  # 1.8 x the AB2 limit, where explicit Euler is stable
    _, euler_run = _run("euler", dt, 1, steps, **WIDE)
    assert euler_run.attrs["status"] == "completed", euler_run.attrs["failure_reason"]
    _, above = _run("adams-bashforth", dt, 1, steps, **WIDE)
    _assert_clean_failure(above, steps)
    reason = above.attrs["failure_reason"]
    assert failure_kind("failed", reason) in ("band", "non-finite"), reason
    assert "(py-pde Adams-Bashforth 2, field dt = " in reason and "1.8 x its stability limit" in reason, reason


def test_crank_nicolson_converges_below_eulers_limit_and_fails_cleanly_above_it():
    config = _config("crank-nicolson", 1e-3, 1, 1, **WIDE)
    limit = _limit(config, "crank-nicolson")
    assert limit == pytest.approx(_limit(config, "euler"))  # dt |lambda| / 2 < 1: Euler's bound
    steps = 20  # convergence of the iteration is decided step by step: no growth to wait for
    _, below = _run("crank-nicolson", float(f"{0.5 * limit:.3g}"), 1, steps, **WIDE, maxerror=1e-12)
    assert below.attrs["status"] == "completed", below.attrs["failure_reason"]
    dt = float(f"{1.5 * limit:.3g}")
    _, above = _run("crank-nicolson", dt, 1, steps, **WIDE, maxerror=1e-12)
    _assert_clean_failure(above, steps)
    reason = above.attrs["failure_reason"]
    assert failure_kind("failed", reason) == "no convergence", reason
    assert reason.startswith(
        "Crank-Nicolson: fixed-point iteration did not converge in 100 iterations "
        "(maxerror 1e-12) at step 1 (field dt = "
    ), reason
    assert "1.5 x its fixed-point limit" in reason, reason
    assert above.attrs["failure_step"] == 1 and above.attrs["failure_time"] == pytest.approx(dt)
