"""The discrete Neumann Laplacian on a cell-centred grid, of order 2 or 4, and the compact stencil of the cells' support.

Every grid is handled as 3-D: a d < 3 grid gets trailing axes of length 1, which
contribute nothing to a Laplacian. Fields are 3-D arrays of any strides (py-pde
keeps ghost cells around its data, so its fields are not contiguous); points are
named by their flat C-order index p, decomposed into (i, j, k) where needed.

Two Laplacians, per axis:

- order 2: (1, -2, 1) / dx^2;
- order 4: (-1, 16, -30, 16, -1) / (12 dx^2).

Neumann conditions on f and on the chemical potential come from mirror ghosts: the
grid is cell-centred, so the wall lies half a spacing beyond the outermost point,
and the ghost at index -1 - g (g = 0, 1) equals the point g (and n + g equals
n - 1 - g): the field continued evenly across the wall. Order 2 needs one ghost
layer (a missing neighbour equals the point itself), order 4 two. Either way the
discrete Laplacian L is symmetric (the even continuation of a symmetric stencil:
L_pq = s(p - q) + s(p + q + 1) near a wall) and negative semi-definite (its DCT-II
symbol is <= 0), so the step matrix of eq. 3.4 is SPD. Two ghost layers reflect onto
distinct points from n = 2 points on an axis; the schema asks for 4
(``config.schema.GridConfig``).

The support (the points where the cells' kernel H > 0) is renumbered compactly with
the layers of neighbours the rates need; ``support_stencil`` builds that numbering and
its neighbour table, on which ``_compact_laplace`` evaluates L. The table's width says
the order: ``STENCIL_SLOTS[order]`` columns (6 or 12).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .compiled import jit as _jit

SPACE_ORDERS = (2, 4)
# neighbour slots a point's Laplacian reads, by order: 2 (or 4) per axis, 3 axes
STENCIL_SLOTS = {2: 6, 4: 12}
# the fourth-order weights, times 1 / dx^2: offsets 0, +-1, +-2
_C4, _N4, _F4 = -30.0 / 12.0, 16.0 / 12.0, -1.0 / 12.0


def stencil_width(order: int) -> int:
    """Columns of the neighbour table for a Laplacian of ``order`` (2 or 4)."""
    if order not in STENCIL_SLOTS:
        raise ValueError(f"space order must be one of {SPACE_ORDERS}, got {order!r}")
    return STENCIL_SLOTS[order]


def spectral_radius(inv_dx2, order: int) -> float:
    """Largest |eigenvalue| of the Neumann Laplacian of ``order``: sum over axes of 4/dx^2 (order 2), 16/3 dx^2 (4).

    The symbols at the highest mode (theta = pi) of (1, -2, 1) and (-1, 16, -30, 16, -1)/12.
    """
    per_axis = 4.0 if order == 2 else 64.0 / 12.0
    stencil_width(order)
    return per_axis * float(np.sum(inv_dx2))


def order_of(nb) -> int:
    """The Laplacian's order a neighbour table was built for (its width, ``STENCIL_SLOTS``)."""
    return 2 if nb.shape[1] == STENCIL_SLOTS[2] else 4


class SupportStencil(Protocol):
    """The support with its compact numbering and stencil (``support_stencil``), as the field steps read it.

    ``support[:n_support]``: flat indices of the points updated; ``coords[:n_halo]``:
    (i, j, k) of the support, then its layers; ``nb[:n_ring]``: the neighbour table.
    ``cells.CellSystem`` and ``solvers._StaticSupport`` are both one.
    """

    support: np.ndarray
    n_support: int
    n_ring: int
    n_halo: int
    nb: np.ndarray
    coords: np.ndarray


@_jit
def mirror(i, n):
    """The point a ghost index i (-2 <= i <= n + 1) stands for: the even continuation across the walls."""
    if i < 0:
        return -1 - i
    if i >= n:
        return 2 * n - 1 - i
    return i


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
def _along(u, i, j, k, a, q):
    """u at (i, j, k) with its index along axis ``a`` replaced by q."""
    if a == 0:
        return u[q, j, k]
    if a == 1:
        return u[i, q, k]
    return u[i, j, q]


@_jit
def _axis_laplace4(u, i, j, k, a, n):
    """(-1, 16, -30, 16, -1) / 12 along axis ``a`` at (i, j, k), times dx^2, with mirror ghosts."""
    if n == 1:
        return 0.0
    idx = i if a == 0 else (j if a == 1 else k)
    near = _along(u, i, j, k, a, mirror(idx - 1, n)) + _along(u, i, j, k, a, mirror(idx + 1, n))
    far = _along(u, i, j, k, a, mirror(idx - 2, n)) + _along(u, i, j, k, a, mirror(idx + 2, n))
    return _N4 * near + _F4 * far + _C4 * u[i, j, k]


@_jit
def laplace4_at(u, i, j, k, shape, inv_dx2):
    """Fourth-order discrete Neumann Laplacian of 3-D ``u`` at (i, j, k) (mirror ghosts)."""
    val = 0.0
    for a in range(3):
        if shape[a] > 1:
            val += _axis_laplace4(u, i, j, k, a, shape[a]) * inv_dx2[a]
    return val


@_jit
def laplace_order_at(u, i, j, k, shape, inv_dx2, order):
    """The Neumann Laplacian of ``order`` (2 or 4) of 3-D ``u`` at (i, j, k)."""
    if order == 2:
        return laplace_at(u, i, j, k, shape, inv_dx2)
    return laplace4_at(u, i, j, k, shape, inv_dx2)


@_jit
def laplace_full(u, shape, inv_dx2, order, out):
    """out = L u on the whole 3-D grid."""
    for i in range(shape[0]):
        for j in range(shape[1]):
            for k in range(shape[2]):
                out[i, j, k] = laplace_order_at(u, i, j, k, shape, inv_dx2, order)


@_jit
def axis_row4(i, n, cols, vals):
    """Row i of the 1-D fourth-order Neumann Laplacian (times dx^2), mirror ghosts folded in.

    Writes its distinct columns into ``cols`` and their weights into ``vals`` (at most 5;
    the diagonal first) and returns how many. n = 1: the zero row (one entry, 0).
    """
    cols[0] = i
    vals[0] = 0.0
    if n == 1:
        return 1
    count = 1
    vals[0] = _C4
    for off in (-2, -1, 1, 2):
        w = _N4 if off == -1 or off == 1 else _F4
        q = mirror(i + off, n)
        found = False
        for e in range(count):
            if cols[e] == q:
                vals[e] += w
                found = True
        if not found:
            cols[count] = q
            vals[count] = w
            count += 1
    return count


# --- the support's stencil ----------------------------------------------------------


@_jit
def _seen(sq, mark, big):
    """Whether a point's stamp ``sq`` puts it in this step's support or one of its layers (see support_stencil)."""
    return sq == -mark or (sq > 0 and sq % big == mark)


@_jit
def _add_layer(start, stop, count, shape, strides, stamp, tag, mark, big, ring, local, coords):
    """Append the unseen axis neighbours of ring[start:stop], stamped ``tag``; return the new count."""
    for m in range(start, stop):
        p = ring[m]
        for a in range(3):
            ia = coords[m, a]
            for side in range(2):
                if (side == 0 and ia == 0) or (side == 1 and ia == shape[a] - 1):
                    continue
                q = p - strides[a] if side == 0 else p + strides[a]
                if not _seen(stamp[q], mark, big):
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
    """Compact numbering of the support and the layers of neighbours its rates read, with its stencil.

    The reach r of the Laplacian (1 for order 2, 2 for order 4) comes from the
    table's width (``nb.shape[1] = 6 r``). ``ring`` lists the support
    (``[:n_support]``), then r layers of axis neighbours (``[n_support:n_ring]``: where
    the chemical potential is needed), then r more (``[n_ring:n_halo]``: where only f
    is read); returns (n_ring, n_halo). For m < n_ring, ``nb[m, s]`` is the compact
    index of neighbour slot s: order 2, axis s // 2 at offset -1, +1 (s % 2); order 4,
    axis s // 4 at offset -1, +1, -2, +2 (s % 4). Beyond a wall the slot holds the
    mirrored point (``mirror``: ``m`` itself for offset 1), so that ``_compact_laplace``
    is the Laplacian of any compact vector at every point of the support and its
    first r layers. ``stamp`` must hold ``mark`` exactly on the support and
    ``coords[:n_support]`` its (i, j, k) (as update_h leaves them); layer 1 gets
    ``-mark``, layer l > 1 ``(l - 1) big + mark``, and all get their coords. Callers
    use a fresh mark per step and ``big`` above any mark.
    """
    n1, n2 = shape[1], shape[2]
    strides = (n1 * n2, n2, 1)
    reach = nb.shape[1] // 6
    for m in range(n_support):
        ring[m] = support[m]
        local[support[m]] = m
    start, count = 0, n_support
    n_ring = n_support
    for layer in range(1, 2 * reach + 1):
        tag = -mark if layer == 1 else (layer - 1) * big + mark
        stop = count
        count = _add_layer(start, stop, count, shape, strides, stamp, tag, mark, big, ring, local, coords)
        start = stop
        if layer == reach:
            n_ring = count
    n_halo = count
    for m in range(n_ring):
        p = ring[m]
        for a in range(3):
            ia = coords[m, a]
            n = shape[a]
            if reach == 1:
                for side in range(2):
                    s = 2 * a + side
                    if (side == 0 and ia == 0) or (side == 1 and ia == n - 1):
                        nb[m, s] = m
                    else:
                        nb[m, s] = local[p - strides[a] if side == 0 else p + strides[a]]
                continue
            for s4, off in enumerate((-1, 1, -2, 2)):
                q = mirror(ia + off, n) if n > 1 else ia
                nb[m, 4 * a + s4] = m if q == ia else local[p + (q - ia) * strides[a]]
    return n_ring, n_halo


@_jit
def _compact_laplace(u, nb, w, m):
    """Laplacian at compact point m (support or its first layers) of a compact vector u; order from nb's width."""
    um = u[m]
    if nb.shape[1] == 6:
        return (
            (u[nb[m, 0]] + u[nb[m, 1]] - 2.0 * um) * w[0]
            + (u[nb[m, 2]] + u[nb[m, 3]] - 2.0 * um) * w[1]
            + (u[nb[m, 4]] + u[nb[m, 5]] - 2.0 * um) * w[2]
        )
    return (
        (_N4 * (u[nb[m, 0]] + u[nb[m, 1]]) + _F4 * (u[nb[m, 2]] + u[nb[m, 3]]) + _C4 * um) * w[0]
        + (_N4 * (u[nb[m, 4]] + u[nb[m, 5]]) + _F4 * (u[nb[m, 6]] + u[nb[m, 7]]) + _C4 * um) * w[1]
        + (_N4 * (u[nb[m, 8]] + u[nb[m, 9]]) + _F4 * (u[nb[m, 10]] + u[nb[m, 11]]) + _C4 * um) * w[2]
    )
