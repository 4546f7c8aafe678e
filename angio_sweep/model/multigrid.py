"""A multigrid V-cycle preconditioner for the restricted SPD solve of eq. 3.4.

The system on the implicit set I (see ``field_kernels``) is

    A d = (diag(1/H + dt mu) + dt M D (L^2)_II) d = rhs,

a biharmonic operator plus a mass term that varies by four orders of magnitude.
Near a cell centre dt M D L^2 dominates (dt 20/dx^4 ~ 6400 against 1/H ~ 1 at
dx = 0.05), which is what makes Jacobi-preconditioned CG slow.

The hierarchy is geometric in its transfers and algebraic in its operators:

- level l + 1 is the set of cells of the 2x-coarser grid that are parents of a
  point of level l; prolongation P_l is cell-centred (tri/bi)linear
  interpolation (weights 3/4, 1/4 per coarsened axis, the wall neighbour
  folded onto the cell itself, which keeps constants), restricted to the
  parents that exist;
- coarse operators are Galerkin products A_{l+1} = P_l^T A_l P_l (SPD because
  A_l is and P_l has full column rank), built with scipy.sparse;
- smoothing is a Chebyshev polynomial in D^{-1} A (D = diag A) on
  [lambda_max / CHEB_RATIO, lambda_max], lambda_max a Gershgorin bound; the same
  polynomial before and after the coarse correction, so the V-cycle is symmetric;
- the coarsest level is solved exactly (dense Cholesky).

The coarse levels (l >= 1) are built from the implicit set and H of one step and
reused for several steps as the cells move ("stale"). The finest level is always
the current step's operator (matrix-free, the stencil CG uses), and its
prolongation is rebuilt each step from the current points to the stale level 1
(points whose parents are missing there get no coarse correction, only
smoothing). Why the result is still an SPD preconditioner, so that CG stays
correct however stale the coarse levels are: the smoother's error propagator
S = q(D^{-1}A) with q(0) = 1 satisfies ||S||_A < 1 when the spectrum of D^{-1}A
lies in (0, lambda_max]; the coarse correction I - P A_c^{-1} P^T A has
eigenvalues <= 1 for any SPD A_c; so the V-cycle's error propagator
E = S (I - P A_c^{-1} P^T A) S is A-self-adjoint with eigenvalues < 1, i.e. the
preconditioner B = (I - E) A^{-1} is symmetric positive definite. A stale
hierarchy only makes B a worse approximation of A^{-1}: more iterations, never
a wrong answer.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numba as nb
import numpy as np
import scipy.sparse as sp

from .bilaplacian import bilaplace_coo
from .stencil import STENCIL_SLOTS

_jit = nb.njit(cache=True, nogil=True, fastmath=False)

CHEB_RATIO = 16.0  # lower end of the smoothed interval: the modes that survive factor-2 coarsening of L^2
COARSEST_MAX = 200  # a level this small is solved by dense Cholesky
MAX_LEVELS = 8


class Hierarchy(NamedTuple):
    """The coarse levels 1..L-1, packed into flat arrays for the compiled V-cycle.

    Level l (1-based in the description, 0-based here as ``l - 1``) has rows
    ``row_off[l]:row_off[l+1]`` of the concatenated vectors; its CSR matrix has
    row pointers ``a_ptr[row_off[l] + l : row_off[l+1] + l + 1]`` (one extra per
    level) into ``a_idx``/``a_val`` (column indices local to the level). ``p_*``
    is the CSR prolongation from level l + 1 to level l (rows of level l), and
    ``pt_*`` its transpose (rows of level l + 1), for l < L - 1. The last level
    is solved with the dense Cholesky factor ``chol`` (lower triangular).
    """

    n_levels: int  # coarse levels
    row_off: np.ndarray
    a_ptr: np.ndarray
    a_idx: np.ndarray
    a_val: np.ndarray
    inv_diag: np.ndarray
    lam_max: np.ndarray
    p_ptr: np.ndarray
    p_idx: np.ndarray
    p_val: np.ndarray
    pt_ptr: np.ndarray
    pt_idx: np.ndarray
    pt_val: np.ndarray
    chol: np.ndarray
    chol_t: np.ndarray  # its transpose, C-contiguous
    level1_map: np.ndarray  # flat index on the 2x-coarser grid -> level-1 index, or -1
    shape1: np.ndarray  # shape of that grid
    degree: int  # Chebyshev degree
    cheb_ratio: float  # smoothed interval [lambda_max / cheb_ratio, lambda_max]


# --- set-up helpers (compiled) -----------------------------------------------------------


@_jit
def _axis_weights(i, n_fine, n_coarse, coarsen):
    """Coarse parents along one axis and their weights (cell-centred linear interpolation)."""
    if not coarsen:
        return i, i, 1.0, 0.0
    c = i // 2
    other = c - 1 if i % 2 == 0 else c + 1
    if other < 0 or other >= n_coarse:
        return c, c, 1.0, 0.0  # wall: fold the outside weight onto the cell itself
    return c, other, 0.75, 0.25


@_jit
def prolongation_coo(coords, n, shape, coarse_shape, coarse_map, rows, cols, vals):
    """COO of P (fine points coords[:n] -> coarse cells listed in ``coarse_map``, flat -> index or -1)."""
    count = 0
    c1, c2 = coarse_shape[1], coarse_shape[2]
    for m in range(n):
        ci = _axis_weights(coords[m, 0], shape[0], coarse_shape[0], shape[0] > 1)
        cj = _axis_weights(coords[m, 1], shape[1], coarse_shape[1], shape[1] > 1)
        ck = _axis_weights(coords[m, 2], shape[2], coarse_shape[2], shape[2] > 1)
        for a in range(2):
            wa = ci[2] if a == 0 else ci[3]
            if wa == 0.0:
                continue
            ia = ci[0] if a == 0 else ci[1]
            for b in range(2):
                wb = cj[2] if b == 0 else cj[3]
                if wb == 0.0:
                    continue
                jb = cj[0] if b == 0 else cj[1]
                for g in range(2):
                    wg = ck[2] if g == 0 else ck[3]
                    if wg == 0.0:
                        continue
                    kg = ck[0] if g == 0 else ck[1]
                    q = coarse_map[(ia * c1 + jb) * c2 + kg]
                    if q >= 0:
                        rows[count] = m
                        cols[count] = q
                        vals[count] = wa * wb * wg
                        count += 1
    return count


@_jit
def _coarse_coords(coords, n, shape, coarse_shape, coarse_map, out):
    """Unique parents of coords[:n] on the coarse grid: fills coarse_map and out; returns their number."""
    c1, c2 = coarse_shape[1], coarse_shape[2]
    count = 0
    for m in range(n):
        i = coords[m, 0] // 2 if shape[0] > 1 else coords[m, 0]
        j = coords[m, 1] // 2 if shape[1] > 1 else coords[m, 1]
        k = coords[m, 2] // 2 if shape[2] > 1 else coords[m, 2]
        q = (i * c1 + j) * c2 + k
        if coarse_map[q] < 0:
            coarse_map[q] = count
            out[count, 0], out[count, 1], out[count, 2] = i, j, k
            count += 1
    return count


@_jit
def dense_cholesky(a):
    """Lower Cholesky factor of the SPD matrix ``a`` (small; LAPACK's threads misbehave on a loaded machine)."""
    n = a.shape[0]
    low = np.zeros_like(a)
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= low[j, k] * low[j, k]
        if s <= 0.0:
            raise ValueError("coarsest multigrid matrix not positive definite")
        d = np.sqrt(s)
        low[j, j] = d
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            low[i, j] = s / d
    return low


def _coarser(shape):
    return np.array([(n + 1) // 2 if n > 1 else 1 for n in shape], np.int64)


def fine_matrix(coords, diag, shape, inv_dx2, coef_l2, order=2):
    """A_U = diag + coef_l2 (L^2)_UU for the points coords (n x 3), as CSR (L the Laplacian of ``order``)."""
    n = coords.shape[0]
    size = int(np.prod(shape))
    index_of = np.full(size, -1, np.int64)
    flat = (coords[:, 0] * shape[1] + coords[:, 1]) * shape[2] + coords[:, 2]
    index_of[flat] = np.arange(n)
    cap = (1 + STENCIL_SLOTS[order]) ** 2 * n
    rows = np.empty(cap, np.int64)
    cols = np.empty(cap, np.int64)
    vals = np.empty(cap)
    cnt = bilaplace_coo(
        coords, n, np.asarray(shape, np.int64), np.asarray(inv_dx2, float), index_of, rows, cols, vals, order
    )
    a = sp.csr_matrix((coef_l2 * vals[:cnt], (rows[:cnt], cols[:cnt])), shape=(n, n))
    a.sum_duplicates()
    return (a + sp.diags(diag)).tocsr()


def _gershgorin(a):
    """Upper bound of the eigenvalues of D^{-1} A: max_i sum_j |a_ij| / a_ii."""
    d = a.diagonal()
    return float((abs(a).sum(axis=1).A1 / d).max())


def build_hierarchy(
    coords,
    diag,
    shape,
    inv_dx2,
    coef_l2,
    degree=3,
    coarsest_max=COARSEST_MAX,
    max_levels=MAX_LEVELS,
    cheb_ratio=CHEB_RATIO,
    order=2,
):
    """The coarse levels for the implicit set ``coords`` (n x 3) with diagonal ``diag`` (1/H + dt mu).

    Returns (Hierarchy, fine CSR A_U) or (None, A_U) if the set is already small
    enough to need no coarse level (then plain Jacobi-CG is used).
    """
    shape = np.asarray(shape, np.int64)
    a = fine_matrix(coords, diag, shape, inv_dx2, coef_l2, order)
    mats, prolongs = [], []
    fine_coords, fine_shape, cur = coords, shape, a
    level1_map = shape1 = None
    while len(mats) < max_levels:
        cshape = _coarser(fine_shape)
        if np.array_equal(cshape, fine_shape):
            break
        cmap = np.full(int(np.prod(cshape)), -1, np.int64)
        ccoords = np.empty((fine_coords.shape[0], 3), np.int64)
        nc = _coarse_coords(fine_coords, fine_coords.shape[0], fine_shape, cshape, cmap, ccoords)
        ccoords = ccoords[:nc].copy()
        cap = 8 * fine_coords.shape[0]
        rows = np.empty(cap, np.int64)
        cols = np.empty(cap, np.int64)
        vals = np.empty(cap)
        cnt = prolongation_coo(fine_coords, fine_coords.shape[0], fine_shape, cshape, cmap, rows, cols, vals)
        p = sp.csr_matrix((vals[:cnt], (rows[:cnt], cols[:cnt])), shape=(fine_coords.shape[0], nc))
        coarse = (p.T @ cur @ p).tocsr()
        coarse.sum_duplicates()
        coarse.sort_indices()
        if level1_map is None:
            level1_map, shape1 = cmap, cshape
        prolongs.append(p)
        mats.append(coarse)
        fine_coords, fine_shape, cur = ccoords, cshape, coarse
        if nc <= coarsest_max:
            break
    if not mats:
        return None, a
    # the P between coarse levels: prolongs[l] maps level l+1 -> level l (prolongs[0] is fine -> level 1,
    # rebuilt per step from the current points instead)
    sizes = np.array([m.shape[0] for m in mats], np.int64)
    row_off = np.zeros(len(mats) + 1, np.int64)
    row_off[1:] = np.cumsum(sizes)
    a_ptr, a_idx, a_val, nnz = [], [], [], 0
    for m in mats:
        a_ptr.append(m.indptr[:] + nnz)
        a_idx.append(m.indices.astype(np.int64))
        a_val.append(m.data)
        nnz += m.nnz
    inv_diag = np.concatenate([1.0 / m.diagonal() for m in mats])
    lam = np.array([_gershgorin(m) for m in mats])
    p_ptr, p_idx, p_val, pt_ptr, pt_idx, pt_val = [np.zeros(1, np.int64)], [], [], [np.zeros(1, np.int64)], [], []
    pn = ptn = 0
    for p in prolongs[1:]:
        p = p.tocsr()
        pt = p.T.tocsr()
        p_ptr.append(p.indptr[1:] + pn)
        p_idx.append(p.indices.astype(np.int64))
        p_val.append(p.data)
        pn += p.nnz
        pt_ptr.append(pt.indptr[1:] + ptn)
        pt_idx.append(pt.indices.astype(np.int64))
        pt_val.append(pt.data)
        ptn += pt.nnz
    empty_i, empty_f = np.zeros(0, np.int64), np.zeros(0)
    chol = dense_cholesky(mats[-1].toarray())
    h = Hierarchy(
        len(mats),
        row_off,
        np.concatenate(a_ptr).astype(np.int64),
        np.concatenate(a_idx),
        np.concatenate(a_val),
        inv_diag,
        lam,
        np.concatenate(p_ptr).astype(np.int64),
        np.concatenate(p_idx) if p_idx else empty_i,
        np.concatenate(p_val) if p_val else empty_f,
        np.concatenate(pt_ptr).astype(np.int64),
        np.concatenate(pt_idx) if pt_idx else empty_i,
        np.concatenate(pt_val) if pt_val else empty_f,
        np.ascontiguousarray(chol),
        np.ascontiguousarray(chol.T),
        level1_map,
        shape1,
        int(degree),
        float(cheb_ratio),
    )
    return h, a


class MultigridPreconditioner:
    """Keeps a coarse hierarchy across steps and decides when to rebuild it.

    Rebuilt every ``rebuild_every`` steps, and sooner when more than
    ``max_orphans`` of the implicit points have no level-1 parent in it (the
    cells have moved off it). Implicit sets under ``min_points`` use Jacobi-CG
    (a V-cycle costs more than it saves there). ``stats`` counts builds and
    their time, for ``solver_info``.
    """

    def __init__(self, rebuild_every: int = 100, max_orphans: float = 0.01, degree: int = 1, min_points: int = 1024):
        self.rebuild_every = int(rebuild_every)
        self.max_orphans = float(max_orphans)
        self.degree = int(degree)
        self.min_points = int(min_points)
        self._hier = None
        self._age = 0
        self._stale = True
        self._key = None
        self.builds = 0
        self.build_time = 0.0
        self.levels = 0

    def hierarchy(self, implicit, n_implicit, coords, inv_h, coef_id, shape, inv_dx2, coef_l2, order=2):
        """The Hierarchy to precondition this step's solve with, or None (use Jacobi); L of ``order``."""
        if n_implicit < self.min_points:
            return None
        key = (
            float(coef_id),
            float(coef_l2),
            tuple(int(v) for v in shape),
            tuple(float(v) for v in inv_dx2),
            int(order),
        )
        if self._hier is None or self._stale or self._age >= self.rebuild_every or key != self._key:
            t0 = time.perf_counter()
            sel = implicit[:n_implicit]
            self._hier, _ = build_hierarchy(
                np.ascontiguousarray(coords[sel]),
                inv_h[sel] + coef_id,
                shape,
                inv_dx2,
                coef_l2,
                degree=self.degree,
                order=order,
            )
            self.build_time += time.perf_counter() - t0
            self.builds += 1
            self._age = 0
            self._stale = False
            self._key = key
            self.levels = 0 if self._hier is None else self._hier.n_levels + 1
        self._age += 1
        return self._hier

    def observe(self, n_implicit: int, orphans: int, iterations: int) -> None:
        """After a solve: rebuild next step if too many points lacked a coarse parent."""
        self._stale = orphans > self.max_orphans * n_implicit
