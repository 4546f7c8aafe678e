"""Every reduction on (the default) against the unreduced model, on each paper scene.

Tolerances are the stated error bounds of the reductions (config.ReductionsConfig):
- H cut-off and field region: |H - H_full| <= h_tol, so f differs by at most
  t_end * h_tol * max|rate / H|, bounded by (M rho (2 + D rho) + mu) with rho =
  4 sum 1/dx^2 the spectral radius of the Laplacian and |w'| <= 2 on the band;
- vanishing terms: identical (zero times the noise, a zero VEGF gradient);
- M = 0 exact update vs backward Euler: |e^-x - 1/(1 + x)| <= x^2 / 2 per step with
  x = dt mu H, so f differs by at most steps * (dt mu H_max)^2 / 2.
"""

import numpy as np
import pytest

from angio_sweep.api import resolve_scene
from angio_sweep.simulation.simulate import run

ALL_OFF = {"ode_exact": False, "h_cutoff": False, "field_region": False, "vanishing_terms": False}
N, T = 48, 0.4


def _pair(scene, off=ALL_OFF, **overrides):
    base = {"grid": {"shape": [N, N]}, "time": {"t_end": T}, "output": {"field_interval": 0.2}, **overrides}
    reduced = run(resolve_scene(scene, **base))
    full = run(resolve_scene(scene, reductions=off, **base))
    for ds in (reduced, full):
        assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
    return reduced, full


def _cutoff_bound(ds):
    dx = 50.0 / N
    rho = 4 * 2 / dx**2
    a = ds.attrs
    rate = a["param_M"] * rho * (2 + a["param_D"] * rho) + a["param_mu"]
    return T * a["stepper_h_tol"] * rate


@pytest.mark.parametrize("scene", ["collision", "chemotaxis", "sprouting", "tumour"])
def test_reductions_within_their_bounds(scene):
    reduced, full = _pair(scene)
    assert reduced.attrs["reductions_h_cutoff"] == 1 and full.attrs["reductions_h_cutoff"] == 0
    assert int(reduced.n_support[-1]) < N * N == int(full.n_support[-1])
    bound = _cutoff_bound(reduced)
    assert float(np.abs(reduced.f - full.f).max()) <= bound
    # the cells see f only through phi(f) and grad f: a change below the bound moves them by less
    assert float(np.abs(reduced.position - full.position).max()) <= 100 * bound


def test_noise_and_vegf_skipping_changes_nothing():
    reduced, full = _pair("collision", off={"vanishing_terms": False}, params={"noise": 0.0})
    np.testing.assert_array_equal(reduced.position.values, full.position.values)
    np.testing.assert_array_equal(reduced.f.values, full.f.values)


def test_exact_ode_update_against_backward_euler():
    # one sensing order for both (pointwise-exact defaults to 2, the semi-implicit stepper to 4): only the
    # field update differs
    reduced, full = _pair("sprouting", params={"M": 0.0}, stepper={"name": "auto", "space_order": 2})
    assert reduced.attrs["stepper_name"] == "pointwise-exact" and full.attrs["stepper_name"] == "semi-implicit"
    steps = int(round(T / 0.002))
    x = 0.002 * reduced.attrs["param_mu"] * float(reduced.h_max.max())
    diff = float(np.abs(reduced.f - full.f).max())
    assert 0 < diff <= steps * x**2 / 2
