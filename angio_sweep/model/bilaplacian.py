"""Entries of L^2, the square of the Neumann Laplacian of order 2 or 4 (``stencil``): what the solves need of it.

The CG's Jacobi preconditioner needs the diagonal of L^2, the multigrid's smoother a
Gershgorin bound of its rows (sum_r |L_pr| sum_q |L_rq|), and its fine level the
matrix itself on the implicit set (as COO entries for scipy). All from a point's grid
coordinates, with the walls' mirror ghosts folded in as ``stencil`` does.
"""

from __future__ import annotations

import numpy as np

from .compiled import jit as _jit
from .stencil import _C4, _F4, _N4, axis_row4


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


@_jit
def _axis_stats4(i, n):
    """(diagonal, sum of squared off-diagonals, sum of |off-diagonals|) of row i of the 1-D fourth-order L (times dx^2).

    Rows two or more points from a wall are the plain stencil; only the others are folded (``axis_row4``).
    """
    if n == 1:
        return 0.0, 0.0, 0.0
    if 2 <= i <= n - 3:
        return _C4, 2.0 * (_N4 * _N4 + _F4 * _F4), 2.0 * (_N4 - _F4)
    cols = np.empty(5, np.int64)
    vals = np.empty(5)
    c = axis_row4(i, n, cols, vals)
    sq = 0.0
    ab = 0.0
    for e in range(1, c):
        sq += vals[e] * vals[e]
        ab += abs(vals[e])
    return vals[0], sq, ab


@_jit
def bilaplace4_diagonal_at(i, j, k, shape, inv_dx2):
    """bilaplace_diagonal_at for the fourth-order L: (sum_a w_a L_a[i_a, i_a])^2 + sum_a w_a^2 sum_j L_a[i_a, j]^2.

    L = sum_a w_a L_a (w_a = 1/dx_a^2), so (L^2)_pp = sum_r L_pr^2 (L is symmetric), and
    L_pr != 0 off the diagonal only along one axis.
    """
    idx = (i, j, k)
    centre = 0.0
    off = 0.0
    for a in range(3):
        d, sq, _ = _axis_stats4(idx[a], shape[a])
        w = inv_dx2[a]
        centre += w * d
        off += w * w * sq
    return centre * centre + off


@_jit
def bilaplace4_abs_rowsum_at(i, j, k, shape, inv_dx2):
    """bilaplace_abs_rowsum_at for the fourth-order L: sum_r |L_pr| sum_q |L_rq|.

    The absolute row sum of L at r is |sum_a w_a L_a[r_a, r_a]| + sum_a w_a sum_{j != r_a} |L_a[r_a, j]|;
    the r with L_pr != 0 are p and its neighbours along one axis.
    """
    idx = (i, j, k)
    d0, _, o0 = _axis_stats4(i, shape[0])
    d1, _, o1 = _axis_stats4(j, shape[1])
    d2, _, o2 = _axis_stats4(k, shape[2])
    centre = inv_dx2[0] * d0 + inv_dx2[1] * d1 + inv_dx2[2] * d2
    offs = inv_dx2[0] * o0 + inv_dx2[1] * o1 + inv_dx2[2] * o2
    acc = abs(centre) * (abs(centre) + offs)
    for a in range(3):
        n = shape[a]
        if n == 1:
            continue
        w = inv_dx2[a]
        da, _, oa = _axis_stats4(idx[a], n)
        if 2 <= idx[a] <= n - 3:
            for off in (-2, -1, 1, 2):
                weight = _N4 if off == -1 or off == 1 else _F4
                d_r, _, o_r = _axis_stats4(idx[a] + off, n)
                row_r = abs(centre + w * (d_r - da)) + offs + w * (o_r - oa)
                acc += abs(w * weight) * row_r
        else:
            cols = np.empty(5, np.int64)
            vals = np.empty(5)
            c = axis_row4(idx[a], n, cols, vals)
            for e in range(1, c):
                d_r, _, o_r = _axis_stats4(cols[e], n)
                row_r = abs(centre + w * (d_r - da)) + offs + w * (o_r - oa)
                acc += abs(w * vals[e]) * row_r
    return acc


@_jit
def _laplace_row(p, i, j, k, shape, strides, inv_dx2, nbr, wgt):
    """Row p = (i, j, k) of the Neumann Laplacian L: its columns into ``nbr``, weights into ``wgt``; the count."""
    c = 0
    diag = 0.0
    idx = (i, j, k)
    for a in range(3):
        for side in range(2):
            if (side == 0 and idx[a] > 0) or (side == 1 and idx[a] < shape[a] - 1):
                nbr[c] = p - strides[a] if side == 0 else p + strides[a]
                wgt[c] = inv_dx2[a]
                diag -= inv_dx2[a]
                c += 1
    nbr[c] = p
    wgt[c] = diag
    return c + 1


@_jit
def _laplace4_row(p, i, j, k, shape, strides, inv_dx2, nbr, wgt):
    """Row p = (i, j, k) of the fourth-order Neumann Laplacian: like _laplace_row (columns may repeat: scipy sums them)."""
    c = 0
    diag = 0.0
    idx = (i, j, k)
    cols = np.empty(5, np.int64)
    vals = np.empty(5)
    for a in range(3):
        ca = axis_row4(idx[a], shape[a], cols, vals)
        diag += inv_dx2[a] * vals[0]
        for e in range(1, ca):
            nbr[c] = p + (cols[e] - idx[a]) * strides[a]
            wgt[c] = inv_dx2[a] * vals[e]
            c += 1
    nbr[c] = p
    wgt[c] = diag
    return c + 1


@_jit
def bilaplace_coo(coords, n, shape, inv_dx2, index_of, rows, cols, vals, order=2):
    """COO entries of (L^2)_UU for the points coords[:n] (``index_of``: flat index -> local or -1).

    (L^2)_pq = sum_r L_pr L_rq over every grid point r (also off U), with the
    Neumann Laplacian L of ``order``. Returns the number of entries written (duplicates
    summed by scipy): at most (1 + 2 d)^2 per point (order 2), (1 + 4 d)^2 (order 4).
    """
    n1, n2 = shape[1], shape[2]
    strides = (n1 * n2, n2, 1)
    count = 0
    nbr = np.empty(13, np.int64)
    wgt = np.empty(13)
    nbr2 = np.empty(13, np.int64)
    wgt2 = np.empty(13)
    for m in range(n):
        i0, j0, k0 = coords[m, 0], coords[m, 1], coords[m, 2]
        p = (i0 * n1 + j0) * n2 + k0
        if order == 2:
            c = _laplace_row(p, i0, j0, k0, shape, strides, inv_dx2, nbr, wgt)  # row p of L
        else:
            c = _laplace4_row(p, i0, j0, k0, shape, strides, inv_dx2, nbr, wgt)
        for s in range(c):
            r = nbr[s]
            ri, rj, rk = r // (n1 * n2), (r // n2) % n1, r % n2
            if order == 2:
                c2 = _laplace_row(r, ri, rj, rk, shape, strides, inv_dx2, nbr2, wgt2)
            else:
                c2 = _laplace4_row(r, ri, rj, rk, shape, strides, inv_dx2, nbr2, wgt2)
            for s2 in range(c2):
                q = index_of[nbr2[s2]]
                if q >= 0:
                    rows[count] = m
                    cols[count] = q
                    vals[count] = wgt[s] * wgt2[s2]
                    count += 1
    return count
