"""A stepper past its stability limit is detected and recorded as failed; nothing non-finite is written."""

import numpy as np

from angio_sweep.api import resolve_scene
from angio_sweep.model.solvers import explicit_h_limit
from angio_sweep.model.simulate import run


def test_explicit_euler_beyond_its_limit_fails_with_step_and_reason():
    config = resolve_scene("tumour", grid={"shape": [256, 256]}, time={"t_end": 0.2},
                           stepper={"name": "pypde", "solver": "euler", "allow_unstable": True},
                           output={"field_interval": 0.002})
    ds = run(config)
    assert ds.attrs["status"] == "failed"
    assert 0 < ds.attrs["failure_step"] < 100
    assert ds.attrs["failure_time"] == ds.attrs["failure_step"] * 0.002
    assert "outside" in ds.attrs["failure_reason"] or "non-finite" in ds.attrs["failure_reason"]
    for name, var in ds.data_vars.items():
        if np.issubdtype(var.dtype, np.floating):
            assert np.all(np.isfinite(var.values)), name
    assert ds.sizes["time"] == ds.attrs["failure_step"]  # snapshots up to the last good step


def test_semi_implicit_is_stable_where_explicit_euler_is_not():
    dx = 50 / 256
    assert 0.002 * explicit_h_limit([dx, dx], 1.0, 1.0, 1.0, 10.0) < 1.0  # H = 1 is past the explicit limit
    ds = run(resolve_scene("tumour", grid={"shape": [256, 256]}, time={"t_end": 0.2}))
    assert ds.attrs["status"] == "completed"
    assert float(ds.f_max.max()) <= 1.0 + 1e-9 and float(ds.f_min.min()) >= 0.0


def test_explicit_euler_below_its_limit_is_stable():
    ds = run(resolve_scene("tumour", grid={"shape": [64, 64]}, time={"t_end": 0.2},
                           stepper={"name": "pypde", "solver": "euler"}))
    assert ds.attrs["status"] == "completed"
