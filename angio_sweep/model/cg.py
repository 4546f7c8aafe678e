"""Conjugate gradients for the increments of eq. 3.4 on the implicit set, and where they start.

Two solves, each compiled serial and threaded (``compiled``): Jacobi-preconditioned,
and preconditioned by one multigrid V-cycle per iteration (``vcycle``). Both start
from a prediction of this step's increments from those of the last steps
(``GuessHistory``, ``GUESS_DEPTH``).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

from .bilaplacian import bilaplace4_abs_rowsum_at, bilaplace_abs_rowsum_at
from .compiled import compiled_as as _compiled_as
from .compiled import jit as _jit
from .compiled import jit_threaded as _jit_threaded
from .implicit_system import _apply_local, _system
from .vcycle import _vcycle, _vcycle_inline, fine_prolongation

# CG's initial guess from the increments of earlier steps: how many it keeps, by name. The
# predictions: d^n ("previous"), 2 d^n - d^{n-1} ("extrapolated", exact for a linear trend),
# d^n + d^{n-1} - d^{n-2} ("three-step", exact for a linear trend plus a period-2 part). The
# period-2 part is there because a cell that its drift pushes into a reflecting wall bounces
# between two positions, one step each, and H with it.
GUESS_DEPTH = {"zero": 0, "previous": 1, "extrapolated": 2, "three-step": 3}


class GuessHistory:
    """The increments of the last ``depth`` steps at every grid point (flat index), for CG's start.

    A ring of planes: ``planes[order[0]]`` is the newest step, ``planes[order[1]]`` the one
    before. A step writes its increments into the oldest plane, which then becomes the
    newest: one write per support point, where shifting would copy every plane.
    """

    def __init__(self, depth: int, size: int):
        self.planes = np.zeros((depth, size if depth else 0))
        # the depth orders the ring passes through, made once: rotate() runs every step
        self._orders = [np.roll(np.arange(depth, dtype=np.int64), k) for k in range(max(depth, 1))]
        self._turn = 0

    @property
    def order(self) -> np.ndarray:
        """Plane indices, newest step first."""
        return self._orders[self._turn]

    @property
    def depth(self) -> int:
        return self.order.size

    def rotate(self) -> None:
        """The oldest plane becomes the newest (to be written by this step)."""
        self._turn = (self._turn + 1) % len(self._orders)


NO_HISTORY = GuessHistory(0, 0)


@nb.njit(inline="always")
def _start_from_guess(x, u, implicit, n_implicit, support, planes, order):
    """x = the prediction of this step's increments (GUESS_DEPTH; ``GuessHistory``'s planes, newest first
    in ``order``); u = x. Returns whether warm."""
    depth = order.size
    if depth == 0:
        return False
    for t in prange(n_implicit):
        p = support[implicit[t]]
        if depth == 1:
            x[t] = planes[order[0], p]
        elif depth == 2:
            x[t] = 2.0 * planes[order[0], p] - planes[order[1], p]
        else:
            x[t] = planes[order[0], p] + planes[order[1], p] - planes[order[2], p]
        u[t] = x[t]
    return True


def _store_history_source(delta, support, n_support, newest):
    """This step's increments (explicit and implicit, all of the support) into the plane ``newest``.

    The explicit ones too: a point near the edge of the implicit set can cross it every
    step (a cell bouncing on a wall), and its guess would otherwise be several steps old.
    """
    for m in prange(n_support):
        newest[support[m]] = delta[m]


def _solve_implicit_source(
    delta,
    b,
    implicit,
    n_implicit,
    support,
    n_halo,
    nb,
    coords,
    shape,
    inv_dx2,
    inv_h,
    coef_l2,
    coef_id,
    rtol,
    maxiter,
    planes,
    order,
):
    """Jacobi-preconditioned CG for the increments on the implicit set, written into ``delta``.

    Compiled twice (serial and threaded, below). ``_apply_local`` is inlined into
    each (numba IR inlining), so its prange loops run on the threads in the
    threaded one; no prange loop writes across iterations.
    """
    nbl, n_local, compact, rhs, inv_diag, diag_id, bnorm2 = _system(
        delta, b, implicit, n_implicit, n_halo, nb, coords, shape, inv_dx2, inv_h, coef_l2, coef_id
    )
    if bnorm2 == 0.0:
        return 0
    x = np.zeros(n_implicit)
    r = rhs.copy()
    z = np.empty(n_implicit)
    u = np.zeros(n_local + 1)  # search direction, local numbering (0 off the implicit set)
    lap = np.zeros(n_local + 1)
    ap = np.empty(n_implicit)
    warm = _start_from_guess(x, u, implicit, n_implicit, support, planes, order)
    if warm:
        _apply_local(u, lap, nbl, n_local, n_implicit, inv_dx2, diag_id, coef_l2, ap)
        for t in prange(n_implicit):
            r[t] -= ap[t]
    rz = 0.0
    for t in prange(n_implicit):
        z[t] = inv_diag[t] * r[t]
        u[t] = z[t]
        rz += r[t] * z[t]
    tol2 = rtol * rtol * bnorm2
    iterations = -1
    for it in range(maxiter):
        pap = _apply_local(u, lap, nbl, n_local, n_implicit, inv_dx2, diag_id, coef_l2, ap)
        alpha = rz / pap
        rr = 0.0
        for t in prange(n_implicit):
            x[t] += alpha * u[t]
            r[t] -= alpha * ap[t]
            rr += r[t] * r[t]
        if rr <= tol2:
            iterations = it + 1
            break
        rz_new = 0.0
        for t in prange(n_implicit):
            z[t] = inv_diag[t] * r[t]
            rz_new += r[t] * z[t]
        beta = rz_new / rz
        rz = rz_new
        for t in prange(n_implicit):
            u[t] = z[t] + beta * u[t]
    for t in prange(n_implicit):
        delta[implicit[t]] = x[t]
    return iterations


def _solve_implicit_mg_source(
    delta,
    b,
    implicit,
    n_implicit,
    support,
    n_halo,
    nb,
    coords,
    shape,
    inv_dx2,
    inv_h,
    coef_l2,
    coef_id,
    rtol,
    maxiter,
    planes,
    order,
    hier,
):
    """CG preconditioned by one multigrid V-cycle per iteration (see ``multigrid``); like _solve_implicit.

    Returns (iterations or -1, points of the implicit set without a level-1 parent in ``hier``).
    """
    nbl, n_local, compact, rhs, inv_diag, diag_id, bnorm2 = _system(
        delta, b, implicit, n_implicit, n_halo, nb, coords, shape, inv_dx2, inv_h, coef_l2, coef_id
    )
    # fine-level prolongation from the (possibly older) level 1, and a Gershgorin bound of D^{-1} A
    p0_idx = np.empty((n_implicit, 8), np.int64)
    p0_val = np.empty((n_implicit, 8))
    fine_prolongation(implicit, coords, n_implicit, shape, hier.shape1, hier.level1_map, p0_idx, p0_val)
    orphans = 0
    lam0 = 0.0
    for t in prange(n_implicit):
        has = False
        for s in range(8):
            if p0_idx[t, s] >= 0:
                has = True
        if not has:
            orphans += 1
        m = implicit[t]
        if nb.shape[1] == 6:
            rowsum = bilaplace_abs_rowsum_at(coords[m, 0], coords[m, 1], coords[m, 2], shape, inv_dx2)
        else:
            rowsum = bilaplace4_abs_rowsum_at(coords[m, 0], coords[m, 1], coords[m, 2], shape, inv_dx2)
        g = (diag_id[t] + coef_l2 * rowsum) * inv_diag[t]
        lam0 = max(lam0, g)
    if bnorm2 == 0.0:
        return 0, orphans
    n_coarse = hier.row_off[hier.n_levels]
    n_tmp = max(n_implicit, n_coarse)
    work = (
        np.empty(n_implicit),
        np.zeros(n_local + 1),
        np.empty(n_implicit),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.empty(n_tmp),
    )
    x = np.zeros(n_implicit)
    r = rhs.copy()
    z = np.empty(n_implicit)
    u = np.zeros(n_local + 1)
    lap = np.zeros(n_local + 1)
    ap = np.empty(n_implicit)
    fine = (lap, nbl, n_local, n_implicit, inv_dx2, diag_id, coef_l2, inv_diag, lam0)
    warm = _start_from_guess(x, u, implicit, n_implicit, support, planes, order)
    if warm:
        _apply_local(u, lap, nbl, n_local, n_implicit, inv_dx2, diag_id, coef_l2, ap)
        for t in prange(n_implicit):
            r[t] -= ap[t]
    tol2 = rtol * rtol * bnorm2
    rr = 0.0
    for t in prange(n_implicit):
        rr += r[t] * r[t]
    iterations = -1
    if rr <= tol2:
        iterations = 0
    else:
        _vcycle(r, z, hier, fine, p0_idx, p0_val, work)
        rz = 0.0
        for t in prange(n_implicit):
            u[t] = z[t]
            rz += r[t] * z[t]
        for it in range(maxiter):
            pap = _apply_local(u, lap, nbl, n_local, n_implicit, inv_dx2, diag_id, coef_l2, ap)
            alpha = rz / pap
            rr = 0.0
            for t in prange(n_implicit):
                x[t] += alpha * u[t]
                r[t] -= alpha * ap[t]
                rr += r[t] * r[t]
            if rr <= tol2:
                iterations = it + 1
                break
            _vcycle(r, z, hier, fine, p0_idx, p0_val, work)
            rz_new = 0.0
            for t in prange(n_implicit):
                rz_new += r[t] * z[t]
            beta = rz_new / rz
            rz = rz_new
            for t in prange(n_implicit):
                u[t] = z[t] + beta * u[t]
    for t in prange(n_implicit):
        delta[implicit[t]] = x[t]
    return iterations, orphans


_solve_implicit = _compiled_as(_solve_implicit_source, "_solve_implicit", _jit)


_solve_implicit_threaded = _compiled_as(_solve_implicit_source, "_solve_implicit_threaded", _jit_threaded)


_store_history = _compiled_as(_store_history_source, "_store_history", _jit)


_store_history_threaded = _compiled_as(_store_history_source, "_store_history_threaded", _jit_threaded)


_solve_implicit_mg = _compiled_as(_solve_implicit_mg_source, "_solve_implicit_mg", _jit)


_solve_implicit_mg_threaded = _compiled_as(
    _solve_implicit_mg_source, "_solve_implicit_mg_threaded", _jit_threaded, {"_vcycle": _vcycle_inline}
)
