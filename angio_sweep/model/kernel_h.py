"""The cells' kernel on the grid, H = sum_i exp(-|x - x_i| / a5) (eq. 3.3), and its support.

H is summed only within a cut-off radius of each cell (``cells.h_cutoff_radius``);
the grid points within it form the support that the field solvers update. Grids
are 3-D arrays (see ``field_kernels``); H is compiled with fastmath (a sum of
positive finite terms).
"""

from __future__ import annotations

import numpy as np
from numba import prange

from .compiled import compiled_as, jit, jit_fast, jit_fast_threaded, threads_for


@jit_fast
def _cell_box(cells, c, lo, dx, shape, radius, lo_idx, hi_idx, centre):
    """Grid index range (inclusive) of the box of half-width ``radius`` around cell c, clipped to the grid."""
    d = cells.shape[1]
    for a in range(3):
        if a < d:
            centre[a] = cells[c, a]
            lo_idx[a] = max(0, int(np.floor((centre[a] - radius - lo[a]) / dx[a] - 0.5)))
            hi_idx[a] = min(shape[a] - 1, int(np.ceil((centre[a] + radius - lo[a]) / dx[a] - 0.5)))
        else:
            centre[a] = 0.0
            lo_idx[a] = 0
            hi_idx[a] = 0


@jit_fast
def _row_chord(centre, rest, lo, dx, j_lo, j_hi, d):
    """The j range of a row of the ball: only the chord of half-width sqrt(rest)."""
    if d > 1:
        half = np.sqrt(rest)
        j_lo = max(j_lo, int(np.floor((centre[1] - half - lo[1]) / dx[1] - 0.5)))
        j_hi = min(j_hi, int(np.ceil((centre[1] + half - lo[1]) / dx[1] - 0.5)))
    return j_lo, j_hi


@jit_fast
def update_h(cells, lo, dx, shape, a5, radius, h, n_old, support, coords, stamp, mark, support_radius=0.0):
    """H = sum_i exp(-|x - x_i|/a5), only within ``radius`` of each cell.

    ``h`` (3-D) is zeroed on the previous support (``coords[:n_old]``), then
    filled. ``support`` and ``coords`` receive the flat indices and (i, j, k)
    of every point within ``max(radius, support_radius)`` of a cell (a larger
    support radius pads the support with points where H = 0, for
    ``refresh_h``); ``stamp``/``mark`` deduplicate points reached from several
    cells. Returns (support size, number of points where H > 0).
    """
    n1, n2 = shape[1], shape[2]
    for m in range(n_old):
        h[coords[m, 0], coords[m, 1], coords[m, 2]] = 0.0
    d = cells.shape[1]
    count = 0
    positive = 0
    r2max = radius * radius
    reach = max(radius, support_radius)
    r2reach = reach * reach
    inv_a5 = 1.0 / a5
    lo_idx = np.zeros(3, np.int64)
    hi_idx = np.zeros(3, np.int64)
    centre = np.zeros(3)
    for c in range(cells.shape[0]):
        _cell_box(cells, c, lo, dx, shape, reach, lo_idx, hi_idx, centre)
        for i in range(lo_idx[0], hi_idx[0] + 1):
            dxi = lo[0] + (i + 0.5) * dx[0] - centre[0]
            rest = r2reach - dxi * dxi
            if rest <= 0.0:
                continue
            j_lo, j_hi = _row_chord(centre, rest, lo, dx, lo_idx[1], hi_idx[1], d)
            for j in range(j_lo, j_hi + 1):
                dyj = (lo[1] + (j + 0.5) * dx[1] - centre[1]) if d > 1 else 0.0
                r2ij = dxi * dxi + dyj * dyj
                if r2ij >= r2reach:
                    continue
                for k in range(lo_idx[2], hi_idx[2] + 1):
                    dzk = (lo[2] + (k + 0.5) * dx[2] - centre[2]) if d > 2 else 0.0
                    r2 = r2ij + dzk * dzk
                    if r2 >= r2reach:
                        continue
                    p = (i * n1 + j) * n2 + k
                    if stamp[p] != mark:
                        stamp[p] = mark
                        h[i, j, k] = 0.0
                        support[count] = p
                        coords[count, 0], coords[count, 1], coords[count, 2] = i, j, k
                        count += 1
                    if r2 < r2max:
                        was_zero = h[i, j, k] == 0.0
                        h[i, j, k] += np.exp(-np.sqrt(r2) * inv_a5)
                        positive += was_zero and h[i, j, k] > 0.0
    return count, positive


@jit_fast
def _add_cell_terms(cells, c, lo, dx, shape, radius, inv_a5, h, first, stride, lo_idx, hi_idx, centre):
    """h += exp(-|x - x_c|/a5) within ``radius`` of cell c, on the rows i = first (mod stride) only.

    One row set per thread lets threads add to H without races, each point getting its
    terms in cell order, as the serial loop (stride 1) adds them.
    """
    d = cells.shape[1]
    r2max = radius * radius
    _cell_box(cells, c, lo, dx, shape, radius, lo_idx, hi_idx, centre)
    i_start = lo_idx[0] + (first - lo_idx[0]) % stride
    for i in range(i_start, hi_idx[0] + 1, stride):
        dxi = lo[0] + (i + 0.5) * dx[0] - centre[0]
        rest = r2max - dxi * dxi
        if rest <= 0.0:
            continue
        j_lo, j_hi = _row_chord(centre, rest, lo, dx, lo_idx[1], hi_idx[1], d)
        if d == 2:  # the common case, without the third axis in the inner loop
            for j in range(j_lo, j_hi + 1):
                dyj = lo[1] + (j + 0.5) * dx[1] - centre[1]
                r2 = dxi * dxi + dyj * dyj
                if r2 < r2max:
                    h[i, j, 0] += np.exp(-np.sqrt(r2) * inv_a5)
            continue
        for j in range(j_lo, j_hi + 1):
            dyj = (lo[1] + (j + 0.5) * dx[1] - centre[1]) if d > 1 else 0.0
            r2ij = dxi * dxi + dyj * dyj
            if r2ij >= r2max:
                continue
            for k in range(lo_idx[2], hi_idx[2] + 1):
                dzk = (lo[2] + (k + 0.5) * dx[2] - centre[2]) if d > 2 else 0.0
                r2 = r2ij + dzk * dzk
                if r2 < r2max:
                    h[i, j, k] += np.exp(-np.sqrt(r2) * inv_a5)


def _refresh_h_source(cells, lo, dx, shape, a5, radius, h, n_support, coords, stride):
    """H again from the current positions, on a support known to contain every point within ``radius`` of a cell.

    The support (``coords[:n_support]``, from update_h with a support radius
    padded by the largest displacement since) is kept: no deduplication, no new
    stencil. The terms are added in the same order as update_h adds them, so H
    agrees with update_h's to rounding (both are compiled with fastmath).
    Compiled twice (serial and threaded, below; see ``refresh_h``): the rows are
    split into ``stride`` sets, i = 0, 1, ..., stride - 1 (mod stride), one per thread.
    """
    for m in prange(n_support):
        h[coords[m, 0], coords[m, 1], coords[m, 2]] = 0.0
    inv_a5 = 1.0 / a5
    for first in prange(stride):
        lo_idx = np.zeros(3, np.int64)
        hi_idx = np.zeros(3, np.int64)
        centre = np.zeros(3)
        for c in range(cells.shape[0]):
            _add_cell_terms(cells, c, lo, dx, shape, radius, inv_a5, h, first, stride, lo_idx, hi_idx, centre)


@jit
def count_positive(h, coords, n):
    """Number of the points coords[:n] where H > 0."""
    count = 0
    for m in range(n):
        count += h[coords[m, 0], coords[m, 1], coords[m, 2]] > 0.0
    return count


_refresh_h = compiled_as(_refresh_h_source, "_refresh_h", jit_fast)
_refresh_h_threaded = compiled_as(_refresh_h_source, "_refresh_h_threaded", jit_fast_threaded)


def refresh_h(cells, lo, dx, shape, a5, radius, h, n_support, coords, threaded=False):
    """H on a kept support (see ``_refresh_h_source``); on numba's threads when ``threaded`` and the support is large.

    Both copies add each point's terms in the same order; they agree to rounding (a few ulps: each
    copy is compiled on its own, with fastmath), and either gives the same H on every call.
    """
    threads = min(threads_for(threaded, n_support), shape[0])
    if threads > 1:
        _refresh_h_threaded(cells, lo, dx, shape, a5, radius, h, n_support, coords, threads)
    else:
        _refresh_h(cells, lo, dx, shape, a5, radius, h, n_support, coords, 1)
