"""The coupled step's order in dt: 1 (Euler cells, semi-implicit Euler field) and 2 (AB2 cells, BDF2 field).

Self-convergence on the tumour scene with its cells started away from the walls
(a cell pushed into a reflecting wall bounces within dt |v| of it, an O(dt) error
that no integrator removes): the differences between runs at dt, dt/2, dt/4
fall by 2^p, p the order.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from angio_sweep.api import run_scene
from angio_sweep.model.second_order import StepMemory

DTS = (0.004, 0.002, 0.001, 0.0005)
T_END = 1.0


def _final(dt: float, time_order: int, **cells):
    ds = run_scene(
        "tumour",
        params={"mu": 10.0, "noise": 0.0},
        cells={"position_mean": [10.0, 0.0], "position_std": [1.0, 4.0], **cells},
        grid={"shape": [64, 64]},
        time={"t_end": T_END, "dt": dt},
        stepper={"name": "semi-implicit", "space_order": 4, "time_order": time_order},
        output={"field_interval": T_END, "cell_interval": T_END},
    )
    assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
    assert ds.attrs["stepper_time_order"] == time_order
    return ds["f"].values[-1], ds["position"].values[-1]


def _observed_orders(time_order: int):
    runs = [_final(dt, time_order) for dt in DTS]
    orders = {}
    for k, name in enumerate(("f", "position")):
        diffs = [np.abs(a[k] - b[k]).max() for a, b in zip(runs, runs[1:])]
        orders[name] = [math.log2(diffs[i] / diffs[i + 1]) for i in range(len(diffs) - 1)]
    return orders


@pytest.mark.parametrize("time_order", [1, 2])
def test_the_coupled_step_converges_at_its_order_in_dt(time_order):
    orders = _observed_orders(time_order)
    for name, observed in orders.items():
        finest = observed[-1]  # the pair of the smallest dts: closest to the asymptotic rate
        assert abs(finest - time_order) < 0.3, (name, observed)


def test_step_memory_forgets_the_points_the_last_step_did_not_change():
    memory = StepMemory(np.array([4, 1, 1]))
    memory.store(np.array([1.0, 2.0]), np.array([0, 1]), 2)
    memory.store(np.array([3.0]), np.array([2]), 1)
    assert memory.started
    np.testing.assert_array_equal(memory.increment, [0.0, 0.0, 3.0, 0.0])
    assert memory.increment3.shape == (4, 1, 1)


@pytest.mark.parametrize("order", [2, 4])
def test_the_threaded_bdf2_right_hand_side_is_the_serial_one(order):
    from angio_sweep.model.cells import GridGeometry
    from angio_sweep.model.second_order import explicit_part_bdf2, explicit_part_bdf2_threaded
    from angio_sweep.model.solvers import _StaticSupport

    rng = np.random.default_rng(1)
    geometry = GridGeometry.from_bounds([[0.0, 4.0], [0.0, 4.0]], [24, 24])
    shape = tuple(int(n) for n in geometry.shape)
    h = np.zeros(shape)
    h[4:20, 4:20, 0] = rng.uniform(0.0, 2.0, (16, 16))
    support = _StaticSupport(geometry.size, order)
    support.refresh(h, geometry)
    f = 1.0 - 0.1 * rng.random(shape)
    inc = 1e-3 * rng.standard_normal(shape)
    args = (support.n_support, support.n_ring, support.n_halo, support.nb, support.coords, geometry.inv_dx2)
    tail = (1.0, 1.0, 10.0, 2e-3 * 2 / 3, 0.3, np.zeros((0, 0, 0)))
    f_serial, f_threaded = f.copy(), f.copy()
    serial = explicit_part_bdf2(f_serial, h, inc, *args, *tail)
    threaded = explicit_part_bdf2_threaded(f_threaded, h, inc, *args, *tail)
    for a, b in zip(serial[:3], threaded[:3]):  # b, 1/H, the increments
        np.testing.assert_array_equal(a, b)
    assert serial[4] == threaded[4]
    np.testing.assert_array_equal(serial[3][: serial[4]], threaded[3][: threaded[4]])  # the implicit set
    np.testing.assert_array_equal(f_serial, f_threaded)
    assert 0 < serial[4] < support.n_support  # both parts present: explicit and implicit points
