"""Short runs of the paper's scenes reproduce its qualitative claims as numbers.

Coarse grids (64 x 64) and t = 6 keep these fast; the claims are about the cells'
collective motion, which these settings already show with wide margins (the
numbers below were measured at 64 x 64 and 128 x 128 and agree to ~10 %).
"""

import numpy as np
import pytest

from angio_sweep.api import resolve_scene
from angio_sweep.simulation.simulate import run


def _run(scene, **overrides):
    ds = run(
        resolve_scene(
            scene,
            grid={"shape": [64, 64]},
            time={"t_end": 6.0},
            output={"field_interval": 3.0, "cell_interval": 0.5},
            **overrides,
        )
    )
    assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
    return ds


def mean_pairwise_distance(p):
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    return d.sum() / (len(p) * (len(p) - 1))


def test_collision_cells_spread_then_keep_drifting_apart():
    ds = _run("collision")
    spread = [mean_pairwise_distance(ds.position.sel(cell_time=t).values) for t in (0.0, 2.0, 6.0)]
    assert spread[1] > 5 * spread[0]  # fast repulsive spread
    assert spread[2] > spread[1] + 1.0  # then slow outward drift


def test_chemotaxis_cells_move_to_larger_x_after_the_spread():
    ds = _run("chemotaxis")
    x = ds.position.sel(axis="x").mean("cell")
    assert float(x.sel(cell_time=6.0) - x.sel(cell_time=1.0)) > 0.6
    assert np.all(np.diff(x.sel(cell_time=slice(1.0, 6.0)).values) > 0)


@pytest.mark.parametrize("model", [0.0, 1.0])
def test_sprouting_cells_advance_in_x(model):
    ds = _run("sprouting", params={"M": model})
    x = ds.position.sel(axis="x").mean("cell")
    assert float(x.sel(cell_time=6.0) - x.sel(cell_time=1.0)) > 2.0
    assert float(ds.mass[-1]) < float(
        ds.mass[0]
    )  # the cells degrade the matrix (how much depends on dx: docs/model.md, departure 8)


def test_tumour_cells_approach_the_source():
    ds = _run("tumour")
    dist = np.linalg.norm(ds.position.values - np.array([50.0, 0.0]), axis=-1).mean(axis=-1)
    assert dist[-1] < dist[0] - 2.0
    assert np.all(np.diff(dist[2:]) < 0)
