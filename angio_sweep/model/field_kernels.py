"""Compiled kernels for the fibronectin field: the support's stencil, the rates, the restricted semi-implicit solve.

Every grid is handled as 3-D: a d < 3 grid gets trailing axes of length 1, which
contribute nothing to a Laplacian. Fields are 3-D arrays of any strides (py-pde
keeps ghost cells around its data, so its fields are not contiguous); points are
named by their flat C-order index p, decomposed into (i, j, k) where needed. Neumann
conditions on f and on the chemical potential come from the cell-centred
reflection rule (a missing neighbour equals the point itself), which makes the
discrete Laplacian L symmetric, so that the step matrix below is SPD.

The semi-implicit step of eq. 3.4,

    (f1 - f0)/dt = H1 [ M L(w'(f0) - D L f1) - mu f1 ],

is solved for the increment d = f1 - f0 on the points where H1 > 0 (the
"support": within the cut-off radius of a cell). Dividing by H1 gives

    (1/H1 + dt (M D L^2 + mu)) d = dt [ M L(w'(f0) - D L f0) - mu f0 ]

which is symmetric positive definite; it is solved by Jacobi-preconditioned
conjugate gradients with d = 0 off the support.

H and its support are computed in ``kernel_h``; how a kernel is compiled twice (serial
and threaded) is in ``compiled``. Why one module of ~820 lines: the support stencil and the
restricted CG solves (Jacobi and multigrid preconditioned, serial and threaded) are one
algorithm on one set of array conventions (3-D views, flat indices, the compact neighbour
table) and share their set-up; split, each part would restate them.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import get_num_threads, prange

from .compiled import THREADED_MIN_POINTS
from .compiled import compiled_as as _compiled_as
from .compiled import jit as _jit
from .compiled import jit_threaded as _jit_threaded
from .compiled import threads_for as _on_threads
from .multigrid import fine_prolongation


@_jit
def laplace_at(u, i, j, k, shape, inv_dx2):
    """Discrete Neumann Laplacian of 3-D ``u`` at (i, j, k)."""
    up = u[i, j, k]
    val = 0.0
    if i > 0:
        val += (u[i - 1, j, k] - up) * inv_dx2[0]
    if i < shape[0] - 1:
        val += (u[i + 1, j, k] - up) * inv_dx2[0]
    if j > 0:
        val += (u[i, j - 1, k] - up) * inv_dx2[1]
    if j < shape[1] - 1:
        val += (u[i, j + 1, k] - up) * inv_dx2[1]
    if k > 0:
        val += (u[i, j, k - 1] - up) * inv_dx2[2]
    if k < shape[2] - 1:
        val += (u[i, j, k + 1] - up) * inv_dx2[2]
    return val


@_jit
def bilaplace_diagonal_at(i, j, k, shape, inv_dx2):
    """Diagonal entry of L @ L at (i, j, k): L_pp^2 + sum of squared off-diagonals.

    Takes grid coordinates, not a flat index: the solves call it once per implicit
    point a step, and decomposing a flat index costs three integer divisions.
    """
    centre = 0.0
    off = 0.0
    idx = (i, j, k)
    for a in range(3):
        w = inv_dx2[a]
        for present in (idx[a] > 0, idx[a] < shape[a] - 1):
            if present:
                centre += w
                off += w * w
    return centre * centre + off


# --- the support's stencil ----------------------------------------------------------


@_jit
def _add_layer(start, stop, count, shape, strides, stamp, tag, mark, ring, local, coords):
    """Append the unseen axis neighbours of ring[start:stop], stamped ``tag``; return the new count."""
    for m in range(start, stop):
        p = ring[m]
        for a in range(3):
            ia = coords[m, a]
            for side in range(2):
                if (side == 0 and ia == 0) or (side == 1 and ia == shape[a] - 1):
                    continue
                q = p - strides[a] if side == 0 else p + strides[a]
                sq = stamp[q]
                if sq != mark and sq != -mark and sq != tag:
                    stamp[q] = tag
                    ring[count] = q
                    local[q] = count
                    for b in range(3):
                        coords[count, b] = coords[m, b]
                    coords[count, a] += -1 if side == 0 else 1
                    count += 1
    return count


@_jit
def support_stencil(support, n_support, shape, stamp, mark, big, ring, local, nb, coords):
    """Compact numbering of the support and two layers of neighbours, with its stencil.

    ``ring`` lists the support (``[:n_support]``), then its axis neighbours
    (``[n_support:n_ring]``), then theirs (``[n_ring:n_halo]``); returns
    (n_ring, n_halo). For m < n_ring, ``nb[m, s]`` is the compact index of
    neighbour slot s (axis s // 2, side s % 2), or ``m`` itself beyond a wall
    (Neumann reflection), so that sum_s (u[nb[m, s]] - u[m]) w_s is the
    Laplacian of any compact vector u at every point of the support and its
    first layer. ``stamp`` must hold ``mark`` exactly on the support and
    ``coords[:n_support]`` its (i, j, k) (as update_h leaves them); the layers
    get ``-mark`` and ``big + mark``, and their coords. Callers use a fresh
    mark per step and ``big`` above any mark.
    """
    n1, n2 = shape[1], shape[2]
    strides = (n1 * n2, n2, 1)
    for m in range(n_support):
        ring[m] = support[m]
        local[support[m]] = m
    n_ring = _add_layer(0, n_support, n_support, shape, strides, stamp, -mark, mark, ring, local, coords)
    n_halo = _add_layer(n_support, n_ring, n_ring, shape, strides, stamp, big + mark, mark, ring, local, coords)
    for m in range(n_ring):
        p = ring[m]
        for a in range(3):
            ia = coords[m, a]
            for side in range(2):
                s = 2 * a + side
                if (side == 0 and ia == 0) or (side == 1 and ia == shape[a] - 1):
                    nb[m, s] = m
                else:
                    nb[m, s] = local[p - strides[a] if side == 0 else p + strides[a]]
    return n_ring, n_halo


@_jit
def _compact_laplace(u, nb, w, m):
    """Laplacian at compact point m (support or first layer) of a compact vector u."""
    um = u[m]
    return (
        (u[nb[m, 0]] + u[nb[m, 1]] - 2.0 * um) * w[0]
        + (u[nb[m, 2]] + u[nb[m, 3]] - 2.0 * um) * w[1]
        + (u[nb[m, 4]] + u[nb[m, 5]] - 2.0 * um) * w[2]
    )


# --- rates -------------------------------------------------------------------------


@_jit
def w_prime(f):
    return 2.0 * f * (f - 1.0) * (2.0 * f - 1.0)


def _rate_without_h_source(f, n_support, n_ring, n_halo, nb, coords, inv_dx2, D, M, mu, out):
    """out[m] = M L(w'(f) - D L f) - mu f at support point m (compact indices)."""
    fc = np.empty(n_halo)
    for m in prange(n_halo):
        fc[m] = f[coords[m, 0], coords[m, 1], coords[m, 2]]
    chem = np.zeros(n_halo)
    for m in prange(n_ring):
        chem[m] = w_prime(fc[m]) - D * _compact_laplace(fc, nb, inv_dx2, m)
    for m in prange(n_support):
        out[m] = M * _compact_laplace(chem, nb, inv_dx2, m) - mu * fc[m]


@_jit
def full_rate(f, h, shape, inv_dx2, D, M, mu, chem, out):
    """H (M L(w'(f) - D L f) - mu f) on the whole 3-D grid, for explicit use and tests."""
    for i in range(shape[0]):
        for j in range(shape[1]):
            for k in range(shape[2]):
                chem[i, j, k] = w_prime(f[i, j, k]) - D * laplace_at(f, i, j, k, shape, inv_dx2)
    for i in range(shape[0]):
        for j in range(shape[1]):
            for k in range(shape[2]):
                out[i, j, k] = h[i, j, k] * (M * laplace_at(chem, i, j, k, shape, inv_dx2) - mu * f[i, j, k])


# --- the restricted SPD solve ------------------------------------------------------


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


def semi_implicit_step(f, h, support, n_support, n_ring, n_halo, nb, coords, shape, inv_dx2, D, M, mu, dt,
                       h_explicit, rtol, maxiter, forcing, history, threaded=False, report=None, preconditioner=None):
    """Advance 3-D ``f`` in place by one step of eq. 3.4 on the support of H.

    Where H <= ``h_explicit`` the step is explicit Euler, d = dt H R(f^n), which
    is stable there when h_explicit is below the explicit limit (see
    ``explicit_h_limit``); elsewhere d solves the SPD system of eq. 3.4 with
    the explicit increments as known neighbour values. h_explicit = 0 solves
    eq. 3.4 wherever H > 0. ``nb``/``coords`` come from support_stencil; the
    support may include points with H = 0 (they do not change). ``forcing``
    (3-D, or size 0) adds dt S where H > 0, for manufactured solutions. ``history``
    (a ``GuessHistory``, or ``NO_HISTORY`` for a cold start) holds the increments
    of the last steps: CG starts from their prediction (see ``GUESS_DEPTH``), and
    this step's increments (on the whole support, explicit and implicit) replace the oldest.
    ``threaded`` runs CG on numba's threads (when numba has more than one) when the
    implicit set has at least THREADED_MIN_POINTS points (the same iterates up to
    summation order), and the explicit part when the support has (the same numbers);
    ``report`` (a dict, optional) then gets ``threads``, numba's thread count.
    ``preconditioner``: None for Jacobi, or a ``multigrid.MultigridPreconditioner``
    (a V-cycle per CG iteration; it keeps its coarse levels between steps and
    falls back to Jacobi on implicit sets below its ``min_points``); ``report``
    then also gets ``preconditioner`` ("jacobi" or "multigrid", for this step).
    Returns the CG iteration count, or -1 if CG did not reach ``rtol``
    (relative residual) within ``maxiter`` iterations.

    Plain Python on purpose: the threaded solver is called from here, not from
    compiled code, because numba's disk cache can crash loading a cached
    function that calls a ``parallel=True`` one (seen with numba 0.68).
    """
    if n_support == 0:
        return 0
    explicit_part = _explicit_part_threaded if _on_threads(threaded, n_support) > 1 else _explicit_part
    b, inv_h, delta, implicit, n_implicit = explicit_part(f, h, n_support, n_ring, n_halo, nb, coords, inv_dx2,
                                                          D, M, mu, dt, h_explicit, forcing)
    if report is not None:
        report.pop("preconditioner", None)  # set again below if this step solves anything
    iterations = 0
    if n_implicit > 0:
        on_threads = _on_threads(threaded, n_implicit) > 1
        if on_threads and report is not None:
            report["threads"] = get_num_threads()
        hier = None
        if preconditioner is not None:
            hier = preconditioner.hierarchy(implicit, n_implicit, coords, inv_h, dt * mu, shape, inv_dx2, dt * M * D)
        if report is not None:
            report["preconditioner"] = "jacobi" if hier is None else "multigrid"
        if hier is None:
            solve = _solve_implicit_threaded if on_threads else _solve_implicit
            iterations = solve(delta, b, implicit, n_implicit, support, n_halo, nb, coords, shape, inv_dx2, inv_h,
                               dt * M * D, dt * mu, rtol, maxiter, history.planes, history.order)
        else:
            solve = _solve_implicit_mg_threaded if on_threads else _solve_implicit_mg
            iterations, orphans = solve(delta, b, implicit, n_implicit, support, n_halo, nb, coords, shape, inv_dx2,
                                        inv_h, dt * M * D, dt * mu, rtol, maxiter, history.planes, history.order, hier)
            preconditioner.observe(n_implicit, orphans, iterations)
    add = _add_implicit_increment_threaded if _on_threads(threaded, n_implicit) > 1 else _add_implicit_increment
    add(f, delta, implicit, n_implicit, coords)
    if history.depth > 0:
        history.rotate()
        store = _store_history_threaded if _on_threads(threaded, n_support) > 1 else _store_history
        store(delta, support, n_support, history.planes[history.order[0]])
    return iterations


def _explicit_part_source(f, h, n_support, n_ring, n_halo, nb, coords, inv_dx2, D, M, mu, dt, h_explicit, forcing):
    """Right-hand side dt R(f^n) (divided by H), 1/H, the explicit increments and the implicit set.

    Also adds the explicit increments to ``f`` (the implicit ones follow the solve).
    Compiled twice (serial and threaded, below): every pass but the compaction of
    the implicit set is a loop over independent points, so both give the same numbers.
    """
    b = np.empty(n_support)
    rate_without_h(f, n_support, n_ring, n_halo, nb, coords, inv_dx2, D, M, mu, b)
    inv_h = np.empty(n_support)
    delta = np.zeros(n_halo)
    for m in prange(n_support):
        i, j, k = coords[m, 0], coords[m, 1], coords[m, 2]
        hv = h[i, j, k]
        inv_h[m] = 1.0 / hv if hv > 0.0 else 0.0  # used on the implicit set only, where H > 0
        b[m] *= dt
        if forcing.size > 0 and hv > 0.0:
            b[m] += dt * forcing[i, j, k] * inv_h[m]
        if hv <= h_explicit:
            delta[m] = hv * b[m]
            f[i, j, k] += delta[m]  # f^n is no longer read (the rates are computed): saves a pass later
    implicit = np.empty(n_support, np.int64)
    n_implicit = 0
    for m in range(n_support):
        if h[coords[m, 0], coords[m, 1], coords[m, 2]] > h_explicit:
            implicit[n_implicit] = m
            n_implicit += 1
    return b, inv_h, delta, implicit, n_implicit


def _add_implicit_increment_source(f, delta, implicit, n_implicit, coords):
    """f += d on the implicit set (_explicit_part has added the explicit increments)."""
    for t in prange(n_implicit):
        m = implicit[t]
        f[coords[m, 0], coords[m, 1], coords[m, 2]] += delta[m]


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

    Returns (nbl, n_local, compact): nbl[l, s] is the local index of neighbour s
    of local point l, or n_local (a slot that stays 0) for points off the ring;
    compact[l] is local point l's compact index. The CG
    vectors then live in arrays of about 1.1 n_implicit entries instead of the
    whole halo, which keeps them in cache.
    """
    to_local = np.full(n_halo, -1, np.int64)
    compact = np.empty(7 * n_implicit, np.int64)
    for t in range(n_implicit):
        to_local[implicit[t]] = t
        compact[t] = implicit[t]
    n_local = n_implicit
    for t in range(n_implicit):
        for s in range(6):
            q = nb[implicit[t], s]
            if to_local[q] < 0:
                to_local[q] = n_local
                compact[n_local] = q
                n_local += 1
    nbl = np.empty((n_local, 6), np.int64)
    for ell in range(n_local):
        for s in range(6):
            q = to_local[nb[compact[ell], s]]
            nbl[ell, s] = q if q >= 0 else n_local
    return nbl, n_local, compact


def _solve_implicit_source(delta, b, implicit, n_implicit, support, n_halo, nb, coords, shape, inv_dx2, inv_h,
                           coef_l2, coef_id, rtol, maxiter, planes, order):
    """Jacobi-preconditioned CG for the increments on the implicit set, written into ``delta``.

    Compiled twice (serial and threaded, below). ``_apply_local`` is inlined into
    each (numba IR inlining), so its prange loops run on the threads in the
    threaded one; no prange loop writes across iterations.
    """
    nbl, n_local, compact, rhs, inv_diag, diag_id, bnorm2 = _system(
        delta, b, implicit, n_implicit, n_halo, nb, coords, shape, inv_dx2, inv_h, coef_l2, coef_id)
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


@_jit
def bilaplace_abs_rowsum_at(i, j, k, shape, inv_dx2):
    """sum_r |L_pr| sum_q |L_rq| at p = (i, j, k): a bound of the absolute row sum of L @ L (for Gershgorin).

    sum_q |L_rq| = 2 |L_rr|, and |L_rr| is the sum of the weights of r's neighbours.
    """
    idx = (i, j, k)
    lpp = 0.0
    for a in range(3):
        if idx[a] > 0:
            lpp += inv_dx2[a]
        if idx[a] < shape[a] - 1:
            lpp += inv_dx2[a]
    acc = 2.0 * lpp * lpp
    for a in range(3):
        for side in range(2):
            if (side == 0 and idx[a] > 0) or (side == 1 and idx[a] < shape[a] - 1):
                # |L_rr| of the neighbour r = p -/+ e_a: lpp with the wall terms along axis a redone
                ra = idx[a] - 1 if side == 0 else idx[a] + 1
                lrr = lpp
                if idx[a] > 0:
                    lrr -= inv_dx2[a]
                if idx[a] < shape[a] - 1:
                    lrr -= inv_dx2[a]
                if ra > 0:
                    lrr += inv_dx2[a]
                if ra < shape[a] - 1:
                    lrr += inv_dx2[a]
                acc += inv_dx2[a] * 2.0 * lrr
    return acc


@nb.njit(inline="always")
def _cheb_coefs(lam_max, ratio):
    hi = lam_max
    lo = lam_max / ratio
    theta = 0.5 * (hi + lo)
    delta = 0.5 * (hi - lo)
    return theta, delta


@nb.njit(inline="always")
def _fine_smooth(b, x, res, dvec, ad, lap, nbl, n_local, n_implicit, w, diag_id, coef_l2, inv_diag, lam, degree,
                 ratio, want_residual):
    """x = q(D^{-1}A) D^{-1} b (Chebyshev, from x = 0) on the fine level; res = b - A x if asked.

    ``dvec`` (n_local + 1 entries, zero past n_implicit) is the vector A is applied to.
    """
    theta, delta = _cheb_coefs(lam, ratio)
    sigma = theta / delta
    rho = 1.0 / sigma
    for t in prange(n_implicit):
        res[t] = b[t]
        x[t] = 0.0
        dvec[t] = inv_diag[t] * b[t] / theta
    for it in range(degree):
        for t in prange(n_implicit):
            x[t] += dvec[t]
        if it == degree - 1 and not want_residual:
            break
        _apply_local(dvec, lap, nbl, n_local, n_implicit, w, diag_id, coef_l2, ad)
        for t in prange(n_implicit):
            res[t] -= ad[t]
        if it == degree - 1:
            break
        rho_new = 1.0 / (2.0 * sigma - rho)
        c1 = rho_new * rho
        c2 = 2.0 * rho_new / delta
        for t in prange(n_implicit):
            dvec[t] = c1 * dvec[t] + c2 * inv_diag[t] * res[t]
        rho = rho_new


@nb.njit(inline="always")
def _csr_apply(hier, lev, x, y):
    """y = A_lev x on the rows of coarse level ``lev`` (vectors of all coarse levels, concatenated).

    The arrays are taken out of the record first: numba otherwise counts references
    to them on every access inside the loop.
    """
    a_ptr, a_idx, a_val = hier.a_ptr, hier.a_idx, hier.a_val
    r0 = hier.row_off[lev]
    n = hier.row_off[lev + 1] - r0
    base = r0 + lev
    for i in prange(n):
        acc = 0.0
        for e in range(a_ptr[base + i], a_ptr[base + i + 1]):
            acc += a_val[e] * x[r0 + a_idx[e]]
        y[r0 + i] = acc


@nb.njit(inline="always")
def _coarse_smooth(hier, lev, b, x, res, dvec, ad, want_residual, accumulate):
    """Chebyshev on coarse level ``lev``: x (+)= q(D^{-1}A) D^{-1} b; res = b - A (the correction) if asked."""
    r0 = hier.row_off[lev]
    n = hier.row_off[lev + 1] - r0
    degree = hier.degree
    theta, delta = _cheb_coefs(hier.lam_max[lev], hier.cheb_ratio)
    sigma = theta / delta
    rho = 1.0 / sigma
    inv_diag = hier.inv_diag
    for i in prange(n):
        g = r0 + i
        res[g] = b[g]
        if not accumulate:
            x[g] = 0.0
        dvec[g] = inv_diag[g] * b[g] / theta
    for it in range(degree):
        for i in prange(n):
            x[r0 + i] += dvec[r0 + i]
        if it == degree - 1 and not want_residual:
            break
        _csr_apply(hier, lev, dvec, ad)
        for i in prange(n):
            res[r0 + i] -= ad[r0 + i]
        if it == degree - 1:
            break
        rho_new = 1.0 / (2.0 * sigma - rho)
        c1 = rho_new * rho
        c2 = 2.0 * rho_new / delta
        for i in prange(n):
            g = r0 + i
            dvec[g] = c1 * dvec[g] + c2 * inv_diag[g] * res[g]
        rho = rho_new


def _vcycle_source(r, z, hier, fine, p0_idx, p0_val, work):
    """z = B r: one symmetric V-cycle (fine level current and matrix-free, coarse levels from ``hier``).

    Compiled as a function of its own for the serial solver (_vcycle) and inlined
    into the threaded one (_vcycle_inline: its prange loops then run on the threads;
    calling a parallel=True function from cached compiled code is what crashed
    numba's cache). Restriction from the finest level is a serial scatter.
    """
    lap, nbl, n_local, n_implicit, w, diag_id, coef_l2, inv_diag, lam0 = fine
    res0, dvec0, ad0, bc, xc, resc, dc, adc, tmp = work
    L = hier.n_levels
    row_off, ch = hier.row_off, hier.chol
    p_ptr, p_idx, p_val, pt_ptr, pt_idx, pt_val = hier.p_ptr, hier.p_idx, hier.p_val, hier.pt_ptr, hier.pt_idx, hier.pt_val
    # fine pre-smoothing, restriction of its residual to level 1 (serial: a scatter)
    _fine_smooth(r, z, res0, dvec0, ad0, lap, nbl, n_local, n_implicit, w, diag_id, coef_l2, inv_diag, lam0,
                 hier.degree, hier.cheb_ratio, True)
    n1 = row_off[1]
    for i in range(n1):
        bc[i] = 0.0
    for t in range(n_implicit):
        for s in range(p0_idx.shape[1]):
            q = p0_idx[t, s]
            if q >= 0:
                bc[q] += p0_val[t, s] * res0[t]
    # down the coarse levels
    for lev in range(L - 1):
        _coarse_smooth(hier, lev, bc, xc, resc, dc, adc, True, False)
        r0n = row_off[lev + 1]
        nn = row_off[lev + 2] - r0n
        base_t = r0n - row_off[1]
        for j in prange(nn):
            acc = 0.0
            for e in range(pt_ptr[base_t + j], pt_ptr[base_t + j + 1]):
                acc += pt_val[e] * resc[row_off[lev] + pt_idx[e]]
            bc[r0n + j] = acc
    # coarsest: dense Cholesky
    r0 = row_off[L - 1]
    n = row_off[L] - r0
    for i in range(n):
        acc = bc[r0 + i]
        for j in range(i):
            acc -= ch[i, j] * tmp[j]
        tmp[i] = acc / ch[i, i]
    cht = hier.chol_t  # the transpose, so that the backward substitution also reads rows
    for i in range(n - 1, -1, -1):
        acc = tmp[i]
        for j in range(i + 1, n):
            acc -= cht[i, j] * xc[r0 + j]
        xc[r0 + i] = acc / cht[i, i]
    # up: prolong, then post-smooth with the same polynomial
    for lev in range(L - 2, -1, -1):
        rl = row_off[lev]
        nl = row_off[lev + 1] - rl
        for i in prange(nl):
            acc = 0.0
            for e in range(p_ptr[rl + i], p_ptr[rl + i + 1]):
                acc += p_val[e] * xc[row_off[lev + 1] + p_idx[e]]
            xc[rl + i] += acc
        _csr_apply(hier, lev, xc, adc)
        for i in prange(nl):
            resc[rl + i] = bc[rl + i] - adc[rl + i]
        _coarse_smooth(hier, lev, resc, xc, resc, dc, adc, False, True)
    for t in prange(n_implicit):
        acc = 0.0
        for s in range(p0_idx.shape[1]):
            q = p0_idx[t, s]
            if q >= 0:
                acc += p0_val[t, s] * xc[q]
        z[t] += acc
    # fine post-smoothing: res = r - A z, z += q(D^{-1}A) D^{-1} res
    for t in prange(n_implicit):
        dvec0[t] = z[t]
    _apply_local(dvec0, lap, nbl, n_local, n_implicit, w, diag_id, coef_l2, ad0)
    for t in prange(n_implicit):
        ad0[t] = r[t] - ad0[t]
    _fine_smooth(ad0, res0, tmp, dvec0, ad0, lap, nbl, n_local, n_implicit, w, diag_id, coef_l2, inv_diag, lam0,
                 hier.degree, hier.cheb_ratio, False)
    for t in prange(n_implicit):
        z[t] += res0[t]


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
        bl_diag = bilaplace_diagonal_at(coords[m, 0], coords[m, 1], coords[m, 2], shape, inv_dx2)
        inv_diag[t] = 1.0 / (diag_id[t] + coef_l2 * bl_diag)
    return nbl, n_local, compact, rhs, inv_diag, diag_id, bnorm2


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


def _solve_implicit_mg_source(delta, b, implicit, n_implicit, support, n_halo, nb, coords, shape, inv_dx2, inv_h,
                              coef_l2, coef_id, rtol, maxiter, planes, order, hier):
    """CG preconditioned by one multigrid V-cycle per iteration (see ``multigrid``); like _solve_implicit.

    Returns (iterations or -1, points of the implicit set without a level-1 parent in ``hier``).
    """
    nbl, n_local, compact, rhs, inv_diag, diag_id, bnorm2 = _system(
        delta, b, implicit, n_implicit, n_halo, nb, coords, shape, inv_dx2, inv_h, coef_l2, coef_id)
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
        rowsum = bilaplace_abs_rowsum_at(coords[m, 0], coords[m, 1], coords[m, 2], shape, inv_dx2)
        g = (diag_id[t] + coef_l2 * rowsum) * inv_diag[t]
        lam0 = max(lam0, g)
    if bnorm2 == 0.0:
        return 0, orphans
    n_coarse = hier.row_off[hier.n_levels]
    n_tmp = max(n_implicit, n_coarse)
    work = (np.empty(n_implicit), np.zeros(n_local + 1), np.empty(n_implicit), np.zeros(n_coarse),
            np.zeros(n_coarse), np.zeros(n_coarse), np.zeros(n_coarse), np.zeros(n_coarse), np.empty(n_tmp))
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


rate_without_h = _compiled_as(_rate_without_h_source, "rate_without_h", _jit)
_rate_without_h_inline = _compiled_as(_rate_without_h_source, "_rate_without_h_inline", nb.njit(inline="always"))
_explicit_part = _compiled_as(_explicit_part_source, "_explicit_part", _jit)
_explicit_part_threaded = _compiled_as(_explicit_part_source, "_explicit_part_threaded", _jit_threaded,
                                       {"rate_without_h": _rate_without_h_inline})
_solve_implicit = _compiled_as(_solve_implicit_source, "_solve_implicit", _jit)
_solve_implicit_threaded = _compiled_as(_solve_implicit_source, "_solve_implicit_threaded", _jit_threaded)
_vcycle = _compiled_as(_vcycle_source, "_vcycle", _jit)
_vcycle_inline = _compiled_as(_vcycle_source, "_vcycle_inline", nb.njit(inline="always"))
_add_implicit_increment = _compiled_as(_add_implicit_increment_source, "_add_implicit_increment", _jit)
_add_implicit_increment_threaded = _compiled_as(_add_implicit_increment_source, "_add_implicit_increment_threaded",
                                                _jit_threaded)
_store_history = _compiled_as(_store_history_source, "_store_history", _jit)
_store_history_threaded = _compiled_as(_store_history_source, "_store_history_threaded", _jit_threaded)
_solve_implicit_mg = _compiled_as(_solve_implicit_mg_source, "_solve_implicit_mg", _jit)
_solve_implicit_mg_threaded = _compiled_as(_solve_implicit_mg_source, "_solve_implicit_mg_threaded", _jit_threaded,
                                           {"_vcycle": _vcycle_inline})


@_jit
def pointwise_exact_step(f, h, n_support, coords, mu, dt):
    """M = 0: f <- f exp(-mu H dt), the exact solution of df/dt = -mu H f over a step."""
    for m in range(n_support):
        i, j, k = coords[m, 0], coords[m, 1], coords[m, 2]
        f[i, j, k] *= np.exp(-mu * h[i, j, k] * dt)


# --- diagnostics and blow-up checks ------------------------------------------------


@_jit
def field_summary(f, shape, inv_dx2, D, cell_volume):
    """(mass, energy, min, max, all finite) of 3-D ``f``.

    The energy sum_p w(f_p) dV + D/2 sum_faces ((f_q - f_p)/dx)^2 dV is the
    discrete functional whose variation is dV (w'(f) - D L f), i.e. the
    Lyapunov functional of the discrete Cahn-Hilliard flow.
    """
    mass = 0.0
    bulk = 0.0
    grad = 0.0
    fmin = np.inf
    fmax = -np.inf
    finite = True
    for i in range(shape[0]):
        for j in range(shape[1]):
            for k in range(shape[2]):
                v = f[i, j, k]
                if not np.isfinite(v):
                    finite = False
                    continue
                mass += v
                bulk += v * v * (1.0 - v) * (1.0 - v)
                fmin = min(fmin, v)
                fmax = max(fmax, v)
                if i < shape[0] - 1:
                    g = f[i + 1, j, k] - v
                    grad += g * g * inv_dx2[0]
                if j < shape[1] - 1:
                    g = f[i, j + 1, k] - v
                    grad += g * g * inv_dx2[1]
                if k < shape[2] - 1:
                    g = f[i, j, k + 1] - v
                    grad += g * g * inv_dx2[2]
    return mass * cell_volume, (bulk + 0.5 * D * grad) * cell_volume, fmin, fmax, finite


@_jit
def check_band(f, lower, upper):
    """Return -1 if every value is finite and within [lower, upper], else the first bad flat index."""
    n0, n1, n2 = f.shape
    for i in range(n0):
        for j in range(n1):
            for k in range(n2):
                v = f[i, j, k]
                if not (v >= lower and v <= upper):
                    return (i * n1 + j) * n2 + k
    return -1



def _check_band_at_source(f, coords, n, lower, upper):
    """check_band on the points coords[:n] only (where a support-only solver changed f).

    The first bad point in the order of coords, also on the threads (a min reduction).
    """
    first = n
    for m in prange(n):
        v = f[coords[m, 0], coords[m, 1], coords[m, 2]]
        if not (v >= lower and v <= upper):
            first = min(first, m)
    if first == n:
        return -1
    return (coords[first, 0] * f.shape[1] + coords[first, 1]) * f.shape[2] + coords[first, 2]


check_band_at_serial = _compiled_as(_check_band_at_source, "check_band_at_serial", _jit)
_check_band_at_threaded = _compiled_as(_check_band_at_source, "_check_band_at_threaded", _jit_threaded)


def check_band_at(f, coords, n, lower, upper, threaded=False):
    """check_band on the points coords[:n]; on numba's threads when ``threaded`` and n is large."""
    check = _check_band_at_threaded if _on_threads(threaded, n) > 1 else check_band_at_serial
    return check(f, coords, n, lower, upper)
