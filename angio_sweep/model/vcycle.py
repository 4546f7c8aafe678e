"""The compiled multigrid V-cycle that preconditions the CG solve of eq. 3.4 (its set-up: ``multigrid``).

One symmetric V-cycle: Chebyshev smoothing on the fine level (matrix-free, the
current step's operator ``implicit_system._apply_local``) and on the coarse levels
(CSR, from ``multigrid.Hierarchy``), restriction by the transposed prolongation, a
dense Cholesky solve on the coarsest level. ``multigrid`` says why the result is an
SPD preconditioner however stale the coarse levels are.
"""

from __future__ import annotations

import numba as nb
from numba import prange

from .compiled import compiled_as as _compiled_as
from .compiled import jit as _jit
from .implicit_system import _apply_local
from .multigrid import _axis_weights


@nb.njit(inline="always")
def _cheb_coefs(lam_max, ratio):
    hi = lam_max
    lo = lam_max / ratio
    theta = 0.5 * (hi + lo)
    delta = 0.5 * (hi - lo)
    return theta, delta


@nb.njit(inline="always")
def _fine_smooth(
    b, x, res, dvec, ad, lap, nbl, n_local, n_implicit, w, diag_id, coef_l2, inv_diag, lam, degree, ratio, want_residual
):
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
    p_ptr, p_idx, p_val, pt_ptr, pt_idx, pt_val = (
        hier.p_ptr,
        hier.p_idx,
        hier.p_val,
        hier.pt_ptr,
        hier.pt_idx,
        hier.pt_val,
    )
    # fine pre-smoothing, restriction of its residual to level 1 (serial: a scatter)
    _fine_smooth(
        r,
        z,
        res0,
        dvec0,
        ad0,
        lap,
        nbl,
        n_local,
        n_implicit,
        w,
        diag_id,
        coef_l2,
        inv_diag,
        lam0,
        hier.degree,
        hier.cheb_ratio,
        True,
    )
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
    _fine_smooth(
        ad0,
        res0,
        tmp,
        dvec0,
        ad0,
        lap,
        nbl,
        n_local,
        n_implicit,
        w,
        diag_id,
        coef_l2,
        inv_diag,
        lam0,
        hier.degree,
        hier.cheb_ratio,
        False,
    )
    for t in prange(n_implicit):
        z[t] += res0[t]


@nb.njit(inline="always")
def fine_prolongation(compact, coords, n_implicit, shape, coarse_shape, coarse_map, p_idx, p_val):
    """Per step: the 8 (at most) level-1 parents of each current implicit point and their weights.

    ``compact[t]`` is the compact index of local point t and ``coords`` the compact
    points' grid coordinates; unused slots get index -1. Inlined into the solvers,
    so that the threaded one runs its loop on the threads.
    """
    c1, c2 = coarse_shape[1], coarse_shape[2]
    for t in prange(n_implicit):
        m = compact[t]
        ci = _axis_weights(coords[m, 0], shape[0], coarse_shape[0], shape[0] > 1)
        cj = _axis_weights(coords[m, 1], shape[1], coarse_shape[1], shape[1] > 1)
        ck = _axis_weights(coords[m, 2], shape[2], coarse_shape[2], shape[2] > 1)
        s = 0
        for a in range(2):
            wa = ci[2] if a == 0 else ci[3]
            ia = ci[0] if a == 0 else ci[1]
            for b in range(2):
                wb = cj[2] if b == 0 else cj[3]
                jb = cj[0] if b == 0 else cj[1]
                for g in range(2):
                    wg = ck[2] if g == 0 else ck[3]
                    kg = ck[0] if g == 0 else ck[1]
                    w = wa * wb * wg
                    q = coarse_map[(ia * c1 + jb) * c2 + kg] if w != 0.0 else -1
                    p_idx[t, s] = q
                    p_val[t, s] = w if q >= 0 else 0.0
                    s += 1


_vcycle = _compiled_as(_vcycle_source, "_vcycle", _jit)


_vcycle_inline = _compiled_as(_vcycle_source, "_vcycle_inline", nb.njit(inline="always"))
