"""The model in d = 1 and d = 3: the same code path, padded to 3-D internally."""

import numpy as np
import pytest
from conftest import ONE_D, three_d

from angio_sweep.api import resolve_scene
from angio_sweep.simulation.simulate import run

THREE_D = three_d([32, 32, 32])


@pytest.mark.parametrize(("layout", "dims"), [(ONE_D, ("time", "x")), (THREE_D, ("time", "z", "y", "x"))])
def test_runs_in_other_dimensions(layout, dims):
    ds = run(resolve_scene("sprouting", time={"t_end": 1.0}, **layout))
    assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
    assert ds.f.dims == dims
    assert ds.position.sizes["axis"] == len(dims) - 1
    x = ds.position.sel(axis="x").mean("cell")
    assert float(x[-1]) > float(x[0]) + 0.3  # towards the VEGF
    assert float(ds.mass[-1]) < float(ds.mass[0])


@pytest.mark.parametrize("layout", [ONE_D, THREE_D])
def test_ode_model_exact_in_other_dimensions(layout):
    ds = run(
        resolve_scene(
            "sprouting",
            params={"M": 0.0, "mu": 10.0, "a1": 0.0, "a2": 0.0},
            time={"t_end": 0.5},
            output={"field_interval": 0.5, "fields": ["f", "H"]},
            **layout,
        )
    )
    np.testing.assert_allclose(ds.f[-1].values, np.exp(-10.0 * 0.5 * ds.H[-1].values), rtol=1e-12)


def test_dimension_mismatch_is_a_clear_error():
    from angio_sweep.config.errors import ConfigError

    with pytest.raises(ConfigError, match=r"cells.position_mean'?: expected 1 entries"):
        resolve_scene("sprouting", grid=ONE_D["grid"])
