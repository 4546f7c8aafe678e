"""The padded support (cells.SUPPORT_MARGIN): rebuilt only when a cell has moved past the margin."""

import numpy as np
import pytest
from test_dimensions import THREE_D

from angio_sweep.api import resolve_scene
from angio_sweep.model import cells as cells_mod
from angio_sweep.model.cells import GridGeometry, as3d
from angio_sweep.simulation.simulate import build_cells, run


def _cells(n, margin, dim=2):
    if dim == 2:
        config = resolve_scene("tumour", grid={"shape": [n, n]}, params={"noise": 0.0})
    else:
        config = resolve_scene(
            "sprouting", params={"noise": 0.0}, **{**THREE_D, "grid": {**THREE_D["grid"], "shape": [n] * 3}}
        )
    g = GridGeometry.from_bounds(config.grid.domain, config.grid.shape)
    c = build_cells(config, g)
    c.support_margin = margin
    return c, g


@pytest.mark.parametrize("dim", [2, 3])
def test_refreshed_h_equals_rebuilt_h_and_stays_on_the_support(rng, dim):
    n = 128 if dim == 2 else 24
    lazy, g = _cells(n, 0.15, dim)
    eager, _ = _cells(n, 0.0, dim)
    h_lazy = as3d(np.zeros([n] * dim))
    h_eager = as3d(np.zeros([n] * dim))
    lazy.update_h(h_lazy)
    eager.update_h(h_eager)
    for _ in range(60):  # random moves of up to 0.02 per cell, drifting: a build every several steps
        move = rng.uniform(-0.005, 0.02, lazy.x.shape) * (rng.random(len(lazy.x)) < 0.5)[:, None]
        lazy.x += move
        eager.x[:] = lazy.x
        lazy.update_h(h_lazy)
        eager.update_h(h_eager)
        np.testing.assert_allclose(h_lazy, h_eager, rtol=1e-14, atol=0)
        assert lazy.n_positive == eager.n_positive == np.count_nonzero(h_eager)
        on_support = np.zeros(h_lazy.size, bool)
        on_support[lazy.support[: lazy.n_support]] = True
        assert on_support[np.flatnonzero(h_eager.ravel() > 0)].all()  # every H > 0 point is updated
    assert 1 < lazy.support_builds < 30  # rebuilt, but not every step
    assert eager.support_builds == 61


def test_support_margin_changes_a_run_only_within_the_cg_tolerance(monkeypatch):
    def once(margin):
        monkeypatch.setattr(cells_mod, "SUPPORT_MARGIN", margin)
        config = resolve_scene(
            "tumour",
            grid={"shape": [96, 96]},
            time={"t_end": 1.0},
            params={"noise": 0.0, "mu": 10.0, "M": 1.0},
            stepper={"name": "semi-implicit", "explicit_safety": 0.0, "cg_rtol": 1e-10},
        )
        ds = run(config)
        assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
        return ds

    eager, lazy = once(0.0), once(0.3)
    # the same points with H > 0 are recorded; the solver works on a padded set
    np.testing.assert_array_equal(eager.n_support.values, lazy.n_support.values)
    # The padding changes CG's start (its points keep zero increments, where a point that left the unpadded
    # support keeps an old one), so the two runs differ by the CG tolerance: at rtol 1e-10 by 1.1e-13 in f and
    # 4.1e-13 in the cells (measured; ~1e-9 at the default rtol 1e-6).
    assert abs(eager.f.isel(time=-1) - lazy.f.isel(time=-1)).max() < 1e-11
    assert abs(eager.position - lazy.position).max() < 1e-11
