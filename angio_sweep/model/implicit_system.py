"""The SPD system of eq. 3.4 on the implicit set: its local numbering, operator, right-hand side and diagonal.

On the implicit set I (the support's points where H is above the explicit limit, see
``field_kernels``) the increment d solves

    (1/H + dt mu + dt M D L^2) d = dt R(f^n) - dt M D L^2 d_explicit,

the explicit increments entering as known neighbour values. The vectors of the
solves live in a local numbering of I and its ring (implicit points first), so that
they stay in cache; ``apply_local`` is the operator there (matrix-free).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

from .bilaplacian import bilaplace4_diagonal_at, bilaplace_diagonal_at
from .compiled import jit as _jit
from .stencil import _compact_laplace


@nb.njit(inline="always")
def _apply_local(u, lap, nbl, n_local, n_implicit, w, diag_id, coef_l2, out):
    """out = ((1/H + coef_id) + coef_l2 L^2) u on the implicit set, in local numbering; returns u . out.

    u and lap have n_local + 1 entries: the implicit points, the rest of their
    ring (u = 0 there) and a zero slot for neighbours outside the ring.
    """
    for ell in prange(n_local):
        lap[ell] = _compact_laplace(u, nbl, w, ell)
    dot = 0.0
    for t in prange(n_implicit):
        out[t] = diag_id[t] * u[t] + coef_l2 * _compact_laplace(lap, nbl, w, t)
        dot += u[t] * out[t]
    return dot


@_jit
def _local_numbering(implicit, n_implicit, n_halo, nb):
    """Renumber the implicit set and its ring contiguously (implicit points first).

    Returns (nbl, n_local, compact): nbl[l, s] is the local index of neighbour slot s
    of local point l, or n_local (a slot that stays 0) for points off the ring;
    compact[l] is local point l's compact index. The CG
    vectors then live in arrays of about 1.1 n_implicit entries (order 2; 1.2 for order 4)
    instead of the whole halo, which keeps them in cache.
    """
    slots = nb.shape[1]
    to_local = np.full(n_halo, -1, np.int64)
    compact = np.empty((slots + 1) * n_implicit, np.int64)
    for t in range(n_implicit):
        to_local[implicit[t]] = t
        compact[t] = implicit[t]
    n_local = n_implicit
    for t in range(n_implicit):
        for s in range(slots):
            q = nb[implicit[t], s]
            if to_local[q] < 0:
                to_local[q] = n_local
                compact[n_local] = q
                n_local += 1
    nbl = np.empty((n_local, slots), np.int64)
    for ell in range(n_local):
        for s in range(slots):
            q = to_local[nb[compact[ell], s]]
            nbl[ell, s] = q if q >= 0 else n_local
    return nbl, n_local, compact


@nb.njit(inline="always")
def _system(delta, b, implicit, n_implicit, n_halo, nb, coords, shape, inv_dx2, inv_h, coef_l2, coef_id):
    """Local numbering, right-hand side (known explicit increments moved over), diagonal parts, |rhs|^2."""
    nbl, n_local, compact = _local_numbering(implicit, n_implicit, n_halo, nb)
    lapc = np.empty(n_halo)
    for ell in prange(n_local):
        m = compact[ell]
        lapc[m] = _compact_laplace(delta, nb, inv_dx2, m)
    rhs = np.empty(n_implicit)
    inv_diag = np.empty(n_implicit)
    diag_id = np.empty(n_implicit)
    bnorm2 = 0.0
    for t in prange(n_implicit):
        m = implicit[t]
        rhs[t] = b[m] - coef_l2 * _compact_laplace(lapc, nb, inv_dx2, m)
        bnorm2 += rhs[t] * rhs[t]
        diag_id[t] = inv_h[m] + coef_id
        if nb.shape[1] == 6:
            bl_diag = bilaplace_diagonal_at(coords[m, 0], coords[m, 1], coords[m, 2], shape, inv_dx2)
        else:
            bl_diag = bilaplace4_diagonal_at(coords[m, 0], coords[m, 1], coords[m, 2], shape, inv_dx2)
        inv_diag[t] = 1.0 / (diag_id[t] + coef_l2 * bl_diag)
    return nbl, n_local, compact, rhs, inv_diag, diag_id, bnorm2
