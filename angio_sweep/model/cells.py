"""The cells as arrays, their noise, and the kernel H they impose on the field.

``CellSystem`` owns the (N, d) arrays x, q, zeta and advances them with the
compiled ``cell_step``; it also keeps H and its support (the grid points within
the cut-off radius of a cell), which the field solvers reuse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .cell_kernels import BOUNDARY_CODES, CELL_PARAM_ORDER, cell_step, cell_velocity, step_arrays
from .kernel_h import count_positive, refresh_h, update_h
from .params import interaction_radii
from .second_order import cell_step_ab2
from .stencil import stencil_width, support_stencil

STAMP_LAYER2 = 1 << 40  # stamps of the second neighbour layer: far above any step count
# padding of the support (a length, like the cut-off radius): the support and its stencil are rebuilt
# only once a cell has moved this far since the last build. Cells move 4e-4 to ~0.02 a step at
# dt = 0.002; the padding adds ((R + m)/R)^2 - 1 (about 10 % at R = 3.06) to the points updated.
SUPPORT_MARGIN = 0.15


def h_cutoff_radius(a5: float, n_cells: int, h_tol: float) -> float:
    """Radius beyond which the omitted part of H = sum exp(-r/a5) is below h_tol.

    Each cell omits at most exp(-R/a5) = h_tol / N, so the total is at most h_tol.
    """
    return a5 * math.log(max(n_cells, 1) / h_tol)


@dataclass
class GridGeometry:
    """A cell-centred Cartesian grid, padded to 3 axes for the kernels."""

    shape: np.ndarray  # (3,) int64
    lo: np.ndarray  # (3,) lower domain edges
    dx: np.ndarray  # (3,) spacings
    dim: int

    @classmethod
    def from_bounds(cls, domain, shape) -> GridGeometry:
        d = len(shape)
        lo = np.zeros(3)
        dx = np.ones(3)
        sh = np.ones(3, np.int64)
        for a, ((lo_a, hi_a), n) in enumerate(zip(domain, shape)):
            lo[a], dx[a], sh[a] = lo_a, (hi_a - lo_a) / n, n
        return cls(sh, lo, dx, d)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def inv_dx2(self) -> np.ndarray:
        inv = 1.0 / self.dx**2
        inv[self.dim :] = 0.0  # padded axes carry no neighbours anyway
        return inv

    @property
    def cell_volume(self) -> float:
        return float(np.prod(self.dx[: self.dim]))

    @property
    def hi(self) -> np.ndarray:
        return self.lo + self.dx * self.shape


def as3d(arr: np.ndarray) -> np.ndarray:
    """View of a 1-, 2- or 3-D field as 3-D (trailing unit axes), never a copy."""
    view = arr.reshape(arr.shape + (1,) * (3 - arr.ndim))
    if not np.shares_memory(view, arr):  # pragma: no cover - numpy adds unit axes as views
        raise RuntimeError("could not view the field as 3-D without copying")
    return view


class NoiseSource:
    """Persistent noise zeta: ``zeta <- decay * zeta + scale * xi`` each step.

    ``paper`` (eq 3.5): decay = 1 - alpha, scale = sqrt(dt), xi ~ N(0, 1) per step.
    ``ou``: Euler-Maruyama of d zeta = -theta zeta dt + dW with theta = alpha/dt_ref;
    xi is the increment of one Brownian path sampled on a lattice of ``dt_path``
    (drawn in time order), so every dt that is a multiple of dt_path sees the same
    path. Both are multiplied by the ``noise`` amplitude; amplitude 0 draws nothing.
    """

    def __init__(self, kind, amplitude, alpha, dt, rng, shape, dt_ref=0.002, dt_path=0.0005):
        self.rng = rng
        self.shape = shape
        self.off = amplitude == 0
        if kind == "paper":
            self.decay = 1.0 - alpha
            self.scale = amplitude * math.sqrt(dt)
            self.substeps = 1
            self.sub_scale = 1.0
        elif kind == "ou":
            ratio = dt / dt_path
            if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
                raise ValueError(f"noise kind 'ou': dt = {dt} must be a whole multiple of noise.dt_path = {dt_path}")
            self.decay = 1.0 - alpha * dt / dt_ref
            self.scale = amplitude
            self.substeps = int(round(ratio))
            self.sub_scale = math.sqrt(dt_path)
        else:
            raise ValueError(f"unknown noise kind {kind!r}")
        self._zero = np.zeros(shape)

    def draw(self) -> np.ndarray:
        if self.off:
            return self._zero
        if self.substeps == 1:
            return self.rng.standard_normal(self.shape) * self.sub_scale
        return self.rng.standard_normal((self.substeps, *self.shape)).sum(axis=0) * self.sub_scale


class CellSystem:
    """Cells (x, q, zeta as (N, d) arrays) coupled to a grid through H."""

    def __init__(
        self,
        x,
        q,
        params: dict,
        geometry: GridGeometry,
        domain,
        vegf_kind,
        vegf_prm,
        boundary: str,
        dt: float,
        noise: NoiseSource,
        h_tol: float,
        stencil: bool = True,
        h_cutoff: bool = True,
        whole_grid: bool = False,
        support_margin: float | None = None,
        threaded: bool = True,
        space_order: int = 2,
        time_order: int = 1,
    ):
        """``stencil = False`` skips the neighbour layers and stencil of the support,
        which only the semi-implicit solver needs (M = 0 has no spatial coupling).
        ``h_cutoff = False`` sums H over the whole grid (no cut-off radius);
        ``whole_grid = True`` makes the support (where solvers update f) the whole
        grid instead of the points where H > 0. Both exist to measure what the
        reductions cost in accuracy. ``support_margin`` pads the support so that it
        and its stencil are rebuilt only when a cell has moved that far (0: every
        step, the original path); H itself is recomputed every step either way.
        ``threaded`` recomputes H on numba's threads on large supports (the serial H to a few ulps).
        ``space_order`` (2 or 4) is the field's: the support's stencil reaches that far, and the
        cells sense f and grad f at that order (``cell_kernels.sense_field``). ``time_order`` 2
        takes Adams-Bashforth 2 steps after the first (``second_order.cell_step_ab2``), 1 Euler steps."""
        self.x = np.array(x, dtype=float)
        self.q = np.array(q, dtype=float)
        self.zeta = np.zeros_like(self.x)
        self.velocity = np.zeros_like(self.x)
        self.geometry = geometry
        self.dt = float(dt)
        self.noise = noise
        p = dict(params)
        p["d_core"], p["d_neutral"], p["d_adh"], p["d_reach"] = interaction_radii(params)
        self.prm = np.array([p[k] for k in CELL_PARAM_ORDER], dtype=float)
        self.a5 = float(params["a5"])
        self.vegf_kind = int(vegf_kind)
        self.vegf_prm = np.asarray(vegf_prm, dtype=float)
        self.boundary = BOUNDARY_CODES[boundary]
        self.dom_lo = np.array([a[0] for a in domain], float)
        self.dom_hi = np.array([a[1] for a in domain], float)
        # without the cut-off, a radius past the domain's diagonal reaches every point
        whole = 2.0 * float(np.linalg.norm(self.dom_hi - self.dom_lo))
        self.radius = h_cutoff_radius(self.a5, len(self.x), h_tol) if h_cutoff else whole
        self.stencil = stencil
        self.whole_grid = whole_grid
        self.threaded = bool(threaded)
        n = geometry.size
        self.support = np.zeros(n, np.int64)
        self.n_support = 0  # points the solvers update (H > 0 there, or a padding point with H = 0)
        self._positive = 0  # points where H > 0 at the last build (see n_positive)
        self._h3 = None
        margin = SUPPORT_MARGIN if support_margin is None else support_margin
        self.support_margin = float(margin) if (h_cutoff and not whole_grid) else 0.0
        self._built_at = None  # positions at the last support build
        self.support_builds = 0
        self.ring = np.zeros(n, np.int64)
        self.n_ring = 0
        self.n_halo = 0
        self.space_order = int(space_order)
        self.nb = np.zeros((n, stencil_width(self.space_order)), np.int64)
        self.coords = np.zeros((n, 3), np.int64)
        self._local = np.zeros(n, np.int64)
        self._stamp = np.zeros(n, np.int64)
        self._mark = 0
        self.steps = 0
        self.time_order = int(time_order)
        self._v_prev = np.zeros_like(self.x)  # the last step's rates, for AB2
        self._r_prev = np.zeros_like(self.x)
        # cell_step's fixed inputs, packed once (cell_kernels.step_arrays)
        self._geom, self._codes, self._step_prm = step_arrays(
            geometry.shape,
            geometry.lo,
            geometry.dx,
            self.dom_lo,
            self.dom_hi,
            self.prm,
            self.vegf_kind,
            self.boundary,
            self.dt,
            noise.decay,
            noise.scale,
            self.space_order,
        )

    @property
    def n_cells(self) -> int:
        return self.x.shape[0]

    def step(self, f3: np.ndarray) -> None:
        """x, q, zeta from step n to n+1, using f^n (eqs 3.1, 3.2, 3.5; AB2 at ``time_order`` 2)."""
        xi = self.noise.draw()
        if self.time_order == 2:
            cell_step_ab2(
                self.x,
                self.q,
                self.zeta,
                xi,
                self.velocity,
                f3,
                self._geom,
                self._codes,
                self._step_prm,
                self.vegf_prm,
                self._v_prev,
                self._r_prev,
                self.steps > 0,
            )
        else:
            cell_step(
                self.x, self.q, self.zeta, xi, self.velocity, f3, self._geom, self._codes, self._step_prm, self.vegf_prm
            )
        self.steps += 1

    def _use_whole_grid(self) -> None:
        n = self.geometry.size
        self.support[:n] = np.arange(n)
        self.coords[:n] = np.column_stack(np.unravel_index(np.arange(n), tuple(self.geometry.shape)))
        self._stamp[:] = self._mark
        self.n_support = n

    def velocity_at(self, f3: np.ndarray) -> np.ndarray:
        """dx/dt of eq. 2.1 at the current x, q and the given f (for snapshots)."""
        g = self.geometry
        out = np.empty_like(self.x)
        cell_velocity(self.x, self.q, f3, g.shape, g.lo, g.dx, self.prm, out, self.space_order)
        return out

    def update_h(self, h3: np.ndarray) -> None:
        """H from the current positions (eq 3.3), in place; refreshes the support when the cells have left it."""
        g = self.geometry
        self._h3 = h3
        if self._built_at is not None and self._within_margin():
            refresh_h(self.x, g.lo, g.dx, g.shape, self.a5, self.radius, h3, self.n_support, self.coords, self.threaded)
            self._positive = -1  # counted when asked
            return
        self._mark += 1
        self.n_support, self._positive = update_h(
            self.x,
            g.lo,
            g.dx,
            g.shape,
            self.a5,
            self.radius,
            h3,
            self.n_support,
            self.support,
            self.coords,
            self._stamp,
            self._mark,
            self.radius + self.support_margin,
        )
        self.support_builds += 1
        if self.support_margin > 0:
            self._built_at = self.x.copy()
        if self.whole_grid:
            self._use_whole_grid()
        if not self.stencil:
            return
        self.n_ring, self.n_halo = support_stencil(
            self.support,
            self.n_support,
            g.shape,
            self._stamp,
            self._mark,
            STAMP_LAYER2,
            self.ring,
            self._local,
            self.nb,
            self.coords,
        )

    @property
    def n_positive(self) -> int:
        """Points where H > 0 (the support may also hold padding points where H = 0)."""
        if self._positive < 0:
            self._positive = int(count_positive(self._h3, self.coords, self.n_support))
        return self._positive

    def _within_margin(self) -> bool:
        """Whether every cell is within support_margin of where it was at the last build (then the support holds)."""
        if self.x.shape != self._built_at.shape:
            return False
        moved2 = np.einsum("ij,ij->i", self.x - self._built_at, self.x - self._built_at)
        return bool(moved2.max(initial=0.0) <= self.support_margin**2)
