"""The second-order coupling in time (``stepper.time_order = 2``): BDF2 for the field, AB2 for the cells.

The first-order step (eqs 3.1-3.4) is explicit Euler for the cells and the
semi-implicit Euler step for f, H taken at the new positions. The second-order
step keeps that order of work and the same SPD solve, with two-step formulas:

- cells (Adams-Bashforth 2): x^{n+1} = x^n + dt (3/2 v^n - 1/2 v^{n-1}), and
  likewise the deterministic part of dq/dt; the noise and the a4 alignment
  (a4 times the displacement actually made) enter as in the first-order step;
- field (semi-implicit BDF2, "SBDF2"): with d = f^{n+1} - f^n and e = f^n - f^{n-1},

      (3 d - e) / (2 dt) = H^{n+1} [ M L w'(2 f^n - f^{n-1}) - (M D L^2 + mu) f^{n+1} ],

  i.e. (1/H + dt' (M D L^2 + mu)) d = dt' R~ + e / (3 H) with dt' = 2 dt / 3 and
  R~ = M L(w'(f^n + e) - D L f^n) - mu f^n: the first-order system at dt'. Where H
  is below the explicit limit the whole rate is extrapolated,
  d = dt' H R(f^n + e) + e / 3 (stable for dt H |lambda| <= 4/3, two thirds of
  explicit Euler's 2, so the explicit limit is scaled by 2/3).

The first step of a run is the first-order one (there is no step n - 1). Both
formulas are second order in dt (``tests/model/test_time_order.py`` measures it).
"""

from __future__ import annotations

import numpy as np
from numba import prange

from .cell_kernels import cell_velocity, vegf_at, wall
from .compiled import compiled_as as _compiled_as
from .compiled import jit as _jit
from .compiled import jit_threaded as _jit_threaded
from .field_kernels import w_prime
from .stencil import _compact_laplace

TIME_ORDERS = (1, 2)
# explicit BDF2 with extrapolation is stable for dt |lambda| <= 4/3, explicit Euler for <= 2
EXPLICIT_LIMIT_FACTOR = 2.0 / 3.0


class StepMemory:
    """The last step's increment f^n - f^{n-1} at every grid point (zero where f did not change)."""

    DT_FACTOR = 2.0 / 3.0  # the BDF2 step solves the first-order system at this times dt

    def __init__(self, shape):
        size = int(np.prod(shape))
        self.increment = np.zeros(size)
        self.increment3 = self.increment.reshape(tuple(int(n) for n in shape))
        self._changed = np.zeros(size, np.int64)
        self._n_changed = 0
        self.started = False  # whether a step has been stored (the next one can be BDF2)

    def store(self, delta, support, n_support) -> None:
        """This step's increments (compact, on ``support[:n_support]``) replace the last one's."""
        _store_increment(self.increment, self._changed, self._n_changed, delta, support, n_support)
        self._n_changed = n_support
        self.started = True

    @staticmethod
    def explicit_part(on_threads: bool):
        """The BDF2 right-hand side's kernel, serial or threaded (the same numbers)."""
        return explicit_part_bdf2_threaded if on_threads else explicit_part_bdf2


@_jit
def _store_increment(increment, changed, n_changed, delta, support, n_support):
    """increment = 0 where the last step changed f, then this step's delta on its support (flat indices)."""
    for m in range(n_changed):
        increment[changed[m]] = 0.0
    for m in range(n_support):
        point = support[m]
        increment[point] = delta[m]
        changed[m] = point


def _explicit_part_bdf2_source(
    f, h, inc, n_support, n_ring, n_halo, nb, coords, inv_dx2, D, M, mu, dt2, h_explicit, forcing
):
    """The BDF2 counterpart of ``field_kernels._explicit_part``: right-hand side, 1/H, explicit increments.

    ``inc`` (3-D) is f^n - f^{n-1}; ``dt2`` is 2 dt / 3. Returns the same tuple, with
    b = dt2 R~ + e / (3 H) on the implicit set and the extrapolated explicit increments
    (already added to ``f``) elsewhere.
    """
    fc = np.empty(n_halo)
    ec = np.empty(n_halo)
    for m in prange(n_halo):
        i, j, k = coords[m, 0], coords[m, 1], coords[m, 2]
        fc[m] = f[i, j, k]
        ec[m] = inc[i, j, k]
    chem_implicit = np.zeros(n_halo)  # w'(f~) - D L f^n
    chem_explicit = np.zeros(n_halo)  # w'(f~) - D L f~
    for m in prange(n_ring):
        wp = w_prime(fc[m] + ec[m])
        lf = _compact_laplace(fc, nb, inv_dx2, m)
        chem_implicit[m] = wp - D * lf
        chem_explicit[m] = wp - D * (lf + _compact_laplace(ec, nb, inv_dx2, m))
    b = np.empty(n_support)
    inv_h = np.empty(n_support)
    delta = np.zeros(n_halo)
    for m in prange(n_support):
        i, j, k = coords[m, 0], coords[m, 1], coords[m, 2]
        hv = h[i, j, k]
        inv_h[m] = 1.0 / hv if hv > 0.0 else 0.0
        source = dt2 * forcing[i, j, k] * inv_h[m] if forcing.size > 0 and hv > 0.0 else 0.0
        if hv <= h_explicit:
            rate = M * _compact_laplace(chem_explicit, nb, inv_dx2, m) - mu * (fc[m] + ec[m])
            b[m] = dt2 * rate + source
            delta[m] = hv * b[m] + ec[m] / 3.0
            f[i, j, k] += delta[m]
        else:
            rate = M * _compact_laplace(chem_implicit, nb, inv_dx2, m) - mu * fc[m]
            b[m] = dt2 * rate + source + ec[m] * inv_h[m] / 3.0
    implicit = np.empty(n_support, np.int64)
    n_implicit = 0
    for m in range(n_support):
        if h[coords[m, 0], coords[m, 1], coords[m, 2]] > h_explicit:
            implicit[n_implicit] = m
            n_implicit += 1
    return b, inv_h, delta, implicit, n_implicit


explicit_part_bdf2 = _compiled_as(_explicit_part_bdf2_source, "explicit_part_bdf2", _jit)
explicit_part_bdf2_threaded = _compiled_as(_explicit_part_bdf2_source, "explicit_part_bdf2_threaded", _jit_threaded)


@_jit
def cell_step_ab2(x, q, zeta, xi, velocity, f, geom, codes, prm, vprm, v_prev, r_prev, started):
    """One AB2 step of eqs 3.1-3.3 for every cell, in place; the first (``started`` False) is Euler.

    Arguments as ``cell_kernels.cell_step``, plus ``v_prev`` and ``r_prev`` (N, d): the
    last step's v and deterministic polarity rate M_q (q0^2 - |q|^2) q + a3 grad c,
    overwritten with this step's. ``velocity`` receives v^n, as in the Euler step.
    """
    n, d = x.shape
    shape, lo, dx, dom_lo, dom_hi = codes[:3], geom[0], geom[1], geom[2], geom[3]
    vkind, boundary, order = codes[3], codes[4], codes[5]
    a3, a4, m_q, q0 = prm[2], prm[3], prm[4], prm[5]
    dt, decay, scale = prm[12], prm[13], prm[14]
    cell_velocity(x, q, f, shape, lo, dx, prm, velocity, order)
    new, old = (1.5, -0.5) if started else (1.0, 0.0)
    grad_c = np.empty(d)
    for i in range(n):
        vegf_at(x[i], vkind, vprm, grad_c)
        q2 = 0.0
        for a in range(d):
            q2 += q[i, a] * q[i, a]
        relax = m_q * (q0 * q0 - q2)
        for a in range(d):
            rate = relax * q[i, a] + a3 * grad_c[a]
            x_new = wall(x[i, a] + dt * (new * velocity[i, a] + old * v_prev[i, a]), dom_lo[a], dom_hi[a], boundary)
            zeta[i, a] = decay * zeta[i, a] + scale * xi[i, a]
            q[i, a] += dt * (new * rate + old * r_prev[i, a] + zeta[i, a]) + a4 * (x_new - x[i, a])
            x[i, a] = x_new
            v_prev[i, a] = velocity[i, a]
            r_prev[i, a] = rate
