"""The production stepper against a converged reference on a short tumour run.

Stability is not accuracy: the semi-implicit step is checked against the same
scene at dt/32 (noise off, so the runs are comparable). The scheme is first
order in time for both cells (3.1-3.3) and field (3.4): halving dt must halve
the error, and the fitted order must be 1 +- 0.2. At dt/32 the whole support
is below the explicit limit, where the step is explicit Euler: it must then
agree with py-pde's own explicit Euler to round-off (an independent check of
the kernels and of the tracker's ordering).
"""

import numpy as np
import pytest

from angio_sweep.api import resolve_scene
from angio_sweep.simulation.simulate import run

T = 0.512  # a whole number of steps for every dt below
DT_REF = 0.002 / 32


def _tumour(dt, n=128, t_end=T, **stepper):
    # second order in space, pinned: the reference is checked against py-pde's explicit Euler, whose operator is
    # the 5-point one; at order 4 the explicit limit is 0.57x as large and dt = 0.004 is not yet asymptotic
    overrides = {"stepper": {"space_order": 2, **stepper}}
    ds = run(
        resolve_scene(
            "tumour",
            grid={"shape": [n, n]},
            time={"t_end": t_end, "dt": dt},
            params={"noise": 0.0},
            output={"field_interval": t_end, "cell_interval": t_end},
            **overrides,
        )
    )
    assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
    return ds


def _errors(ds, ref):
    field = float(np.abs(ds.f.isel(time=-1) - ref.f.isel(time=-1)).max())
    diff = ds.position.isel(cell_time=-1) - ref.position.isel(cell_time=-1)
    cells = float(np.sqrt((diff**2).sum("axis").mean()))
    return field, cells


@pytest.fixture(scope="module")
def reference():
    return _tumour(DT_REF)


def test_first_order_against_converged_reference(reference):
    dts = [0.004, 0.002, 0.001, 0.0005]
    errors = np.array([_errors(_tumour(dt), reference) for dt in dts])
    for column, what in ((0, "field max error"), (1, "cell RMS error")):
        slope = np.polyfit(np.log(dts), np.log(errors[:, column]), 1)[0]
        assert abs(slope - 1.0) < 0.2, (what, errors[:, column], slope)
        ratios = errors[:-1, column] / errors[1:, column]
        assert np.all((ratios > 1.6) & (ratios < 2.5)), (what, ratios)
    # the reference itself is off by about e(0.002) * DT_REF / 0.002, well below every error measured
    assert np.all(errors[1] * DT_REF / 0.002 < errors[-1] / 2)


@pytest.mark.slow
def test_reference_equals_pypde_explicit_euler():
    ours = _tumour(DT_REF, t_end=0.128)
    stock = _tumour(DT_REF, t_end=0.128, name="pypde", solver="euler")
    assert float(ours.f.min()) < 0.95  # the cells did degrade f
    np.testing.assert_allclose(stock.f.values, ours.f.values, rtol=0, atol=1e-12)
    np.testing.assert_allclose(stock.position.values, ours.position.values, rtol=0, atol=1e-12)


def test_second_order_in_space_on_a_smooth_scene():
    """With a5 = 1 the kernel H is resolved on every grid here (dx <= 1.6 = a5 / 0.6),
    so the coupled model converges at the scheme's second order in space (``space_order = 2``, pinned: the
    default is 4): f (RMS, after linear interpolation of the reference onto each grid) and the cells (RMS).
    The same dt everywhere: only the spatial error differs between the runs."""

    def smooth(n):
        ds = run(
            resolve_scene(
                "tumour",
                grid={"shape": [n, n]},
                time={"t_end": 0.5},
                params={"noise": 0.0, "a5": 1.0},
                stepper={"name": "auto", "space_order": 2},
                output={"field_interval": 0.5, "cell_interval": 0.5},
            )
        )
        assert ds.attrs["status"] == "completed"
        return ds

    ref = smooth(256)
    f_ref = ref.f.isel(time=-1)
    ns = [32, 64, 128]
    field, cells = [], []
    for n in ns:
        ds = smooth(n)
        f = ds.f.isel(time=-1)
        field.append(float(np.sqrt(((f - f_ref.interp(x=f.x, y=f.y)) ** 2).mean())))
        diff = ds.position.isel(cell_time=-1) - ref.position.isel(cell_time=-1)
        cells.append(float(np.sqrt((diff**2).sum("axis").mean())))
    for what, errors in (("field", field), ("cells", cells)):
        slope = np.polyfit(np.log([50 / n for n in ns]), np.log(errors), 1)[0]
        assert abs(slope - 2.0) < 0.3, (what, errors, slope)
