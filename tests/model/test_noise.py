"""The persistent noise zeta (eq 3.5; docs/model.md, departure 5), statistically and exactly.

``NoiseSource`` gives (decay, scale, draw); ``cell_step`` applies
zeta <- decay zeta + scale xi (its algebra is checked exactly in test_cell_terms).
Here: the distribution of what that update produces.

Statistical tolerances: every bound is a two-sided quantile at a false-failure
probability of P_FAIL = 1e-6 per check (the samples are exact Gaussians, so the
sample mean is normal and the scaled sum of squares chi-square).
"""

import numpy as np
import pytest
from scipy import stats

from angio_sweep.model.cells import NoiseSource

P_FAIL = 1e-6
Z = stats.norm.isf(P_FAIL / 2)  # ~ 4.89


def _chi2_ok(sum_sq_over_var, dof):
    """sum of dof squared N(0, var) samples / var lies in the central 1 - P_FAIL of chi2(dof)."""
    return stats.chi2.ppf(P_FAIL / 2, dof) <= sum_sq_over_var <= stats.chi2.isf(P_FAIL / 2, dof)


@pytest.mark.parametrize("dt", [0.002, 0.0005])
def test_paper_rule_one_step_increment_has_variance_amplitude2_dt(dt):
    """zeta^n - (1 - alpha) zeta^{n-1} = amplitude sqrt(dt) N(0, 1): mean 0, variance amplitude^2 dt
    (amplitude 0.7, 400 000 samples: the chi-square band is +-0.8 %, a wrong power of dt is off by 50x)."""
    amp, alpha, shape = 0.7, 0.1, (200_000, 2)
    noise = NoiseSource("paper", amp, alpha, dt, np.random.default_rng(11), shape)
    assert noise.decay == 1 - alpha
    zeta_prev = np.random.default_rng(3).normal(size=shape)
    zeta = noise.decay * zeta_prev + noise.scale * noise.draw()
    inc = (zeta - (1 - alpha) * zeta_prev).ravel()
    var = amp**2 * dt
    assert abs(inc.mean()) <= Z * np.sqrt(var / inc.size)
    assert _chi2_ok(np.sum(inc**2) / var, inc.size), np.mean(inc**2) / var


def test_paper_rule_variance_after_n_steps():
    """From zeta^0 = 0: Var zeta^n = amplitude^2 dt (1 - (1-alpha)^{2n}) / (1 - (1-alpha)^2)."""
    amp, alpha, dt, n, shape = 1.3, 0.1, 0.002, 15, (100_000, 2)
    noise = NoiseSource("paper", amp, alpha, dt, np.random.default_rng(12), shape)
    zeta = np.zeros(shape)
    for _ in range(n):
        zeta = noise.decay * zeta + noise.scale * noise.draw()
    var = amp**2 * dt * (1 - (1 - alpha) ** (2 * n)) / (1 - (1 - alpha) ** 2)
    assert abs(zeta.mean()) <= Z * np.sqrt(var / zeta.size)
    assert _chi2_ok(np.sum(zeta**2) / var, zeta.size), np.mean(zeta**2) / var


def _ou_moments_discrete(z0, theta, dt, n, amp):
    """Mean and variance of Euler-Maruyama zeta^{k+1} = (1 - theta dt) zeta^k + amp dW after n steps."""
    rho = 1 - theta * dt
    return z0 * rho**n, amp**2 * dt * (1 - rho ** (2 * n)) / (1 - rho**2)


def _ou_moments_exact(z0, theta, t, amp):
    return z0 * np.exp(-theta * t), amp**2 / (2 * theta) * (1 - np.exp(-2 * theta * t))


@pytest.mark.parametrize("dt", [0.002, 0.001, 0.0005])
def test_ou_mean_and_variance_at_t(dt):
    """d zeta = -theta zeta dt + sigma dW, theta = alpha / 0.002 = 50, sigma = amplitude = 0.8,
    zeta(0) = 0.5, t = 0.04 (theta t = 2).

    The sample mean and variance at t match the scheme's own moments (Euler-Maruyama, exact
    for the discrete recursion) within the P_FAIL bands, and those are the exact OU moments
    z0 exp(-theta t), sigma^2 (1 - exp(-2 theta t)) / (2 theta) up to the scheme's first-order
    error, which is bounded by theta dt (1 + theta t) times the exact value and halves with dt.
    """
    amp, alpha, t, z0, shape = 0.8, 0.1, 0.04, 0.5, (50_000, 2)
    theta = alpha / 0.002
    n = int(round(t / dt))
    noise = NoiseSource("ou", amp, alpha, dt, np.random.default_rng(13), shape)
    zeta = np.full(shape, z0)
    for _ in range(n):
        zeta = noise.decay * zeta + noise.scale * noise.draw()
    mean_d, var_d = _ou_moments_discrete(z0, theta, dt, n, amp)
    mean_x, var_x = _ou_moments_exact(z0, theta, t, amp)
    samples = zeta.ravel()
    assert abs(samples.mean() - mean_d) <= Z * np.sqrt(var_d / samples.size), (samples.mean(), mean_d)
    assert _chi2_ok(np.sum((samples - mean_d) ** 2) / var_d, samples.size), np.mean((samples - mean_d) ** 2) / var_d
    for discrete, exact in ((mean_d, mean_x), (var_d, var_x)):
        assert abs(discrete - exact) <= theta * dt * (1 + theta * t) * exact
    # against the exact OU moments directly: statistical band plus the scheme's error
    assert abs(samples.mean() - mean_x) <= Z * np.sqrt(var_d / samples.size) + abs(mean_d - mean_x)
    m = samples.size
    band = max(1 - stats.chi2.ppf(P_FAIL / 2, m - 1) / m, stats.chi2.isf(P_FAIL / 2, m - 1) / m - 1)
    assert abs(samples.var() - var_x) <= band * var_d + abs(var_d - var_x)


def test_ou_scheme_error_is_first_order_in_dt():
    """The discrete moments converge to the exact OU ones with error ~ dt (ratio ~2 per halving)."""
    theta, t = 50.0, 0.04
    mean_x, var_x = _ou_moments_exact(0.5, theta, t, 1.0)
    errs = [
        np.subtract(_ou_moments_discrete(0.5, theta, dt, int(round(t / dt)), 1.0), (mean_x, var_x))
        for dt in (0.002, 0.001, 0.0005, 0.00025)
    ]
    ratios = np.abs(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios


def test_ou_equals_the_paper_rule_coefficients_at_dt_ref():
    """At dt = 0.002 the OU step is the paper's: decay 1 - alpha, increment variance dt."""
    ou = NoiseSource("ou", 1.0, 0.1, 0.002, np.random.default_rng(0), (3, 2))
    paper = NoiseSource("paper", 1.0, 0.1, 0.002, np.random.default_rng(0), (3, 2))
    assert ou.decay == pytest.approx(paper.decay, rel=1e-15)
    assert (ou.scale * ou.sub_scale) ** 2 * ou.substeps == pytest.approx(paper.scale**2, rel=1e-12)


@pytest.mark.parametrize(("coarse_dt", "fine_dt"), [(0.002, 0.0005), (0.001, 0.0005), (0.002, 0.001)])
def test_ou_refinements_share_one_brownian_path(coarse_dt, fine_dt):
    """Same seed: each coarse increment is the sum of the fine increments over the same interval,
    so refining dt refines the same Brownian path (the lattice dt_path = 0.0005 is drawn in time order)."""
    shape, n_coarse = (4, 3), 12
    ratio = int(round(coarse_dt / fine_dt))
    coarse = NoiseSource("ou", 1.0, 0.1, coarse_dt, np.random.default_rng(21), shape)
    fine = NoiseSource("ou", 1.0, 0.1, fine_dt, np.random.default_rng(21), shape)
    dw_coarse = np.array([coarse.scale * coarse.draw() for _ in range(n_coarse)])
    dw_fine = np.array([fine.scale * fine.draw() for _ in range(n_coarse * ratio)])
    np.testing.assert_allclose(dw_coarse, dw_fine.reshape(n_coarse, ratio, *shape).sum(axis=1), rtol=1e-12, atol=1e-15)
    # and the increments are Brownian: variance dt each (a loose check; the exact one is above)
    assert np.var(dw_fine) == pytest.approx(fine_dt, rel=0.5)


def test_ou_rejects_a_dt_off_the_path_lattice():
    with pytest.raises(ValueError, match="whole multiple"):
        NoiseSource("ou", 1.0, 0.1, 0.0007, np.random.default_rng(0), (2, 2))


def test_amplitude_zero_draws_nothing():
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    noise = NoiseSource("paper", 0.0, 0.1, 0.002, rng, (2, 2))
    assert np.all(noise.draw() == 0) and rng.bit_generator.state == state
