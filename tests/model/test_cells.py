"""Cell dynamics against analytic solutions, the numpy reference, and the coupling to f."""

import numpy as np
import pytest
from scipy.optimize import brentq

from angio_sweep.api import resolve_scene
from angio_sweep.model.cell_kernels import g1
from angio_sweep.simulation.simulate import run

PHI1 = 10 * np.exp(-4.0)  # phi(f = 1) = a1 exp(-4)


def _still_field(**params):
    """M = 0 and mu = 0: f stays 1 everywhere, so phi(f) = phi(1) and grad f = 0."""
    return {"M": 0.0, "mu": 0.0, "noise": 0.0, **params}


def _two_cells(r0, dt, t_end):
    config = resolve_scene(
        "collision",
        params=_still_field(a4=0.0),
        cells={
            "count": 2,
            "positions": [[25.0 - r0 / 2, 0.0], [25.0 + r0 / 2, 0.0]],
            "polarities": [[0.0, 10.0], [0.0, 10.0]],
        },  # |q| = q0: no polarity transient
        grid={"shape": [16, 16]},
        time={"t_end": t_end, "dt": dt},
        output={"field_interval": t_end, "cell_interval": t_end},
    )
    ds = run(config)
    assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
    pos = ds.position.isel(cell_time=-1).values
    return np.linalg.norm(pos[1] - pos[0])


def test_two_cell_repulsion_matches_analytic_at_first_order():
    """r(t) = d_core - (d_core - r0) exp(-2 phi(1) F_rep t / d_core)."""
    r0, t_end, d_core, f_rep = 4.0, 2.0, 12.0, 5.0
    exact = d_core - (d_core - r0) * np.exp(-2 * PHI1 * f_rep * t_end / d_core)
    dts = [0.008, 0.004, 0.002, 0.001]
    errors = [abs(_two_cells(r0, dt, t_end) - exact) for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert abs(slope - 1.0) < 0.1, (errors, slope)
    # forward Euler's leading error for r' = -k (r - d_core): t k^2 (d_core - r) dt / 2 at the end time
    k = 2 * PHI1 * f_rep / d_core
    leading = t_end * k**2 * (d_core - exact) * 0.002 / 2
    assert abs(_two_cells(r0, 0.002, t_end) - exact) == pytest.approx(leading, rel=0.1)


def test_single_cell_speed_and_polarity_fixed_point():
    config = resolve_scene(
        "chemotaxis",
        params=_still_field(),
        cells={"count": 1, "positions": [[10.0, 0.0]], "polarities": [[0.0, 1.0]]},
        grid={"shape": [16, 16]},
        time={"t_end": 4.0},
        output={"field_interval": 4.0, "cell_interval": 0.002},
    )
    ds = run(config)
    speed = np.linalg.norm(ds.velocity.values[:-1, 0], axis=-1)
    np.testing.assert_allclose(speed, PHI1, rtol=1e-13)
    q = ds.polarity.values[-1, 0]
    assert q[1] / q[0] < 1e-3  # the heading has turned to +x
    # fixed point of M_q (q0^2 - s^2) s + a3 * 100 + a4 * phi(1) = 0 (the step map has the same one)
    s = brentq(lambda s: (100 - s**2) * s + 100 + 0.1 * PHI1, 10, 11)
    assert np.linalg.norm(q) == pytest.approx(s, rel=1e-9)
    assert s == pytest.approx(10.467, abs=1e-3)


def test_interaction_g1_continuous_and_signed():
    radii = (12.0, 18.0, 18.408, 22.008)
    for r in radii:
        assert g1(r - 1e-9, *radii, 5.0, 1.0) == pytest.approx(g1(r + 1e-9, *radii, 5.0, 1.0), abs=1e-6)
    assert g1(6.0, *radii, 5.0, 1.0) == pytest.approx(-2.5)
    assert g1(18.408, *radii, 5.0, 1.0) == pytest.approx(1.0)
    assert g1(30.0, *radii, 5.0, 1.0) == 0.0


def test_ode_model_with_still_cells_is_exactly_exponential():
    """M = 0, cells held still (a1 = a2 = 0): f = exp(-mu H t) pointwise."""
    mu, t_end = 10.0, 0.5
    config = resolve_scene(
        "sprouting",
        params={"M": 0.0, "mu": mu, "a1": 0.0, "a2": 0.0},
        grid={"shape": [64, 64]},
        time={"t_end": t_end},
        output={"field_interval": 0.25, "fields": ["f", "H"]},
    )
    ds = run(config)
    assert ds.attrs["stepper_name"] == "pointwise-exact"
    h = ds.H.isel(time=-1).values
    np.testing.assert_allclose(ds.f.isel(time=-1).values, np.exp(-mu * h * t_end), rtol=1e-12, atol=0)
    np.testing.assert_array_equal(ds.position.isel(cell_time=0), ds.position.isel(cell_time=-1))


def test_moving_cells_degrade_f_where_they_go():
    """A cell driven along +x leaves a trail of low f; f far from its path is untouched.

    This is the proof that H reaches the compiled solver through the state: a
    frozen H would leave f = 1 at the cell's later positions.
    """
    config = resolve_scene(
        "chemotaxis",
        params={"noise": 0.0, "mu": 100.0},
        cells={"count": 1, "positions": [[5.0, 0.0]], "polarities": [[1.0, 0.0]]},
        grid={"shape": [128, 128]},
        time={"t_end": 2.0},
        output={"field_interval": 2.0, "cell_interval": 0.1},
    )
    ds = run(config)
    path = ds.position.values[:, 0]
    assert path[-1, 0] - path[0, 0] > 0.3  # it moved
    f = ds.f.isel(time=-1)
    end = f.sel(x=path[-1, 0], y=path[-1, 1], method="nearest")
    start = f.sel(x=path[0, 0], y=path[0, 1], method="nearest")
    assert float(end) < 0.9 and float(start) < 0.9
    far = f.where((abs(f.x - 40) < 5) & (abs(f.y) < 5), drop=True)
    assert float(far.min()) == 1.0


def test_same_seed_same_numbers_and_pairing_across_models():
    base = {
        "grid": {"shape": [32, 32]},
        "time": {"t_end": 0.2},
        "output": {"field_interval": 0.1, "cell_interval": 0.002},
    }
    a = run(resolve_scene("sprouting", seed=3, **base))
    b = run(resolve_scene("sprouting", seed=3, **base))
    np.testing.assert_array_equal(a.f.values, b.f.values)
    np.testing.assert_array_equal(a.position.values, b.position.values)
    c = run(resolve_scene("sprouting", seed=4, **base))
    assert not np.array_equal(a.position.values[0], c.position.values[0])
    # M = 0 and M = 1 share the draw and the noise: step 1 uses only f^0 = 1, so it is identical;
    # later steps see different fields and part ways (at one sensing order: pointwise-exact defaults to 2)
    same_order = {"name": "auto", "space_order": a.attrs["stepper_space_order"]}
    ode = run(resolve_scene("sprouting", seed=3, params={"M": 0.0}, stepper=same_order, **base))
    for k in (0, 1):
        np.testing.assert_array_equal(ode.position.values[k], a.position.values[k])
        np.testing.assert_array_equal(ode.polarity.values[k], a.polarity.values[k])
    assert not np.array_equal(ode.position.values[-1], a.position.values[-1])


def test_initial_draw_follows_the_paper():
    config = resolve_scene("tumour", grid={"shape": [16, 16]})
    from angio_sweep.simulation.inputs import initial_cells, rng_streams

    x, q = initial_cells(config, rng_streams(0)[0])
    assert x.shape == (20, 2) and np.all(x[:, 0] >= 0)
    assert np.all(q == [1.0, 0.0])
    assert np.any(x[:, 0] == 0.05)  # the paper's x < 0 -> 0.05 rule applied to some cells
