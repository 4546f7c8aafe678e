"""The py-pde tracker that couples cells and field, and the run's recorder.

py-pde's Controller calls ``CellTracker.handle`` once at t = 0, after every
step of size dt, and once more at the end time. At step n the state holds
f^n; the tracker records what is due, checks f for blow-up, then advances the
cells to x^{n+1} (using f^n) and writes H^{n+1} into the state, so that the
solver's next step computes f^{n+1} with H^{n+1}: the order of eqs 3.1-3.4.
The extra call at the end time only records: it never takes a step.
"""

from __future__ import annotations

import math

import numpy as np
from pde.trackers.base import TrackerBase
from pde.trackers.interrupts import ConstantInterrupts

from .cell_kernels import CELL_PARAM_ORDER, VEGF_GAUSSIAN, VEGF_LINEAR
from .cells import CellSystem, as3d
from .field_kernels import check_band, check_band_at, field_summary
from .solvers import SimulationFailed


class Recorder:
    """Preallocated snapshots of fields, cells and diagnostics."""

    def __init__(
        self, n_steps: int, field_every: int, cell_every: int, field_shape, n_cells: int, dim: int, save_h: bool
    ):
        self.field_steps = np.unique(np.r_[np.arange(0, n_steps + 1, field_every), n_steps])
        self.cell_steps = np.unique(np.r_[np.arange(0, n_steps + 1, cell_every), n_steps])
        nf, nc = len(self.field_steps), len(self.cell_steps)
        self.f = np.full((nf, *field_shape), np.nan)
        self.h = np.full((nf, *field_shape), np.nan) if save_h else None
        self.diag = {k: np.full(nf, np.nan) for k in ("mass", "energy", "f_min", "f_max", "h_max", "n_support")}
        self.x = np.full((nc, n_cells, dim), np.nan)
        self.q = np.full((nc, n_cells, dim), np.nan)
        self.v = np.full((nc, n_cells, dim), np.nan)
        self.n_field = 0
        self.n_cell = 0

    def due_field(self, step: int) -> bool:
        return self.n_field < len(self.field_steps) and self.field_steps[self.n_field] == step

    def due_cells(self, step: int) -> bool:
        return self.n_cell < len(self.cell_steps) and self.cell_steps[self.n_cell] == step

    def record_field(self, f, h, summary, n_support):
        k = self.n_field
        self.f[k] = f
        if self.h is not None:
            self.h[k] = h
        mass, energy, fmin, fmax, _ = summary
        for key, val in zip(
            ("mass", "energy", "f_min", "f_max", "h_max", "n_support"),
            (mass, energy, fmin, fmax, float(h.max()), n_support),
        ):
            self.diag[key][k] = val
        self.n_field += 1

    def record_cells(self, cells: CellSystem, f3):
        k = self.n_cell
        self.x[k], self.q[k], self.v[k] = cells.x, cells.q, cells.velocity_at(f3)
        self.n_cell += 1


Q_GROWTH = 1000.0  # the default bound on |q|: this factor times polarity_scale
NOISE_SIGMAS = 10.0  # |zeta| is bounded by this many standard deviations per component


def polarity_scale(cells: CellSystem, n_steps: int, checks) -> float:
    """The largest |q| eq. 2.7 allows with these parameters (docs/model.md 6.6): a bound no correct run exceeds.

    |q| obeys d|q|/dt <= M_q (q0^2 - |q|^2) |q| + F, with F a bound on the forcing
    a3 |grad c| + |zeta| + a4 |dx/dt|:

    - |grad c| <= |slope| (linear), |A| sqrt(2 k / e) (Gaussian), 0 (none);
    - |dx/dt| <= phi_max (1 + (N - 1) max(F_rep, F_att)) + a2 sqrt(d) (f_upper - f_lower) / min dx,
      phi_max = a1 exp(-4 f_lower): the largest speed while f stays in [f_lower, f_upper], which the
      f check enforces; so a bound on the speed is implied by it and needs no check of its own;
    - |zeta| <= NOISE_SIGMAS standard deviations per component (its variance is
      s^2 sum_k decay^(2k) over the run's steps).

    For M_q > 0, |q| then never exceeds max(|q(0)|, q0, s*), s* the root of
    M_q (s^2 - q0^2) s = F; for M_q = 0 it grows at most linearly, |q(0)| + F t_end.
    """
    p = dict(zip(CELL_PARAM_ORDER, cells.prm))
    d = cells.geometry.dim
    if cells.vegf_kind == VEGF_LINEAR:
        grad_c = float(np.linalg.norm(cells.vegf_prm[1:]))
    elif cells.vegf_kind == VEGF_GAUSSIAN:
        grad_c = abs(float(cells.vegf_prm[0])) * math.sqrt(2.0 * float(cells.vegf_prm[1]) / math.e)
    else:
        grad_c = 0.0
    phi_max = p["a1"] * math.exp(-4.0 * min(checks.f_lower, 1.0))
    forces = 1.0 + (cells.n_cells - 1) * max(p["F_rep"], p["F_att"])
    spread = max(checks.f_upper - checks.f_lower, 1.0)
    speed = phi_max * forces + p["a2"] * math.sqrt(d) * spread / float(np.min(cells.geometry.dx[:d]))
    noise = cells.noise
    if noise.off:
        zeta = 0.0
    else:
        step = noise.scale * noise.sub_scale * math.sqrt(noise.substeps)
        r = noise.decay**2
        try:
            total = float(n_steps) if r == 1 else (1.0 - r**n_steps) / (1.0 - r)
        except OverflowError:
            total = math.inf
        zeta = NOISE_SIGMAS * step * math.sqrt(d * max(total, 1.0))
    forcing = p["a3"] * grad_c + zeta + p["a4"] * speed
    q_start = float(np.sqrt(np.max(np.sum(cells.q**2, axis=1)))) if cells.n_cells else 0.0
    if p["M_q"] > 0:
        roots = np.roots([p["M_q"], 0.0, -p["M_q"] * p["q0"] ** 2, -forcing])
        s_star = float(max(r.real for r in roots if abs(r.imag) < 1e-9 * max(1.0, abs(r))))
        return max(q_start, p["q0"], s_star, 1.0)
    return max(q_start + forcing * n_steps * cells.dt, p["q0"], 1.0)


class CellTracker(TrackerBase):
    """Advances the cells one step per dt and keeps H in the state current."""

    name = "angio-cells"

    def __init__(
        self,
        cells: CellSystem,
        n_steps: int,
        recorder: Recorder,
        checks,
        D: float,
        progress=None,
        support_only: bool = False,
    ):
        """``support_only``: the solver changes f only on the support of H (the
        project's solvers), so the per-step blow-up check can look there alone."""
        super().__init__(interrupts=ConstantInterrupts(cells.dt))
        self.support_only = support_only
        self.cells = cells
        self.n_steps = n_steps
        self.recorder = recorder
        self.checks = checks
        self.D = D
        self.progress = progress
        self.energy_limit = None
        if checks.q_max is None:
            scale = polarity_scale(cells, n_steps, checks)
            self.q_limit = Q_GROWTH * scale
            self.q_limit_text = (
                f"the bound {self.q_limit:.3g} (checks.q_max unset: {Q_GROWTH:g} x {scale:.4g}, "
                f"the largest |q| these parameters allow)"
            )
        else:
            self.q_limit = checks.q_max
            self.q_limit_text = f"checks.q_max = {checks.q_max:g}"
        g = cells.geometry
        self._inv_dx2 = g.inv_dx2
        self._volume = g.cell_volume

    def initialize(self, field, info=None):
        self.cells.update_h(as3d(field.data[1]))  # H^0 from x^0
        return super().initialize(field, info)

    def handle(self, state, t: float) -> None:
        n = self.cells.steps
        f3 = as3d(state.data[0])
        h3 = as3d(state.data[1])
        self._check(f3, n)
        if self.recorder.due_field(n):
            self._record_field(state, f3, n)
        if self.recorder.due_cells(n):
            self.recorder.record_cells(self.cells, f3)
        if self.progress is not None:
            self.progress(n, self.n_steps)
        if n >= self.n_steps:
            return  # the Controller's extra call at the end time
        self.cells.step(f3)
        if not np.all(np.isfinite(self.cells.x)) or not np.all(np.isfinite(self.cells.q)):
            raise SimulationFailed("non-finite cell position or polarity", n + 1, (n + 1) * self.cells.dt)
        norms = np.hypot.reduce(self.cells.q, axis=1)  # no overflow to inf for finite q
        if norms.size and norms.max() > self.q_limit:
            i = int(np.argmax(norms))
            raise SimulationFailed(
                f"|q| = {norms[i]:.3g} of cell {i} exceeds {self.q_limit_text}", n + 1, (n + 1) * self.cells.dt
            )
        self.cells.update_h(h3)

    def _check(self, f3, n):
        if n % self.checks.check_every and n != self.n_steps:
            return
        lower, upper = self.checks.f_lower, self.checks.f_upper
        if self.support_only and n != self.n_steps:
            # the last step changed f only where H^n > 0: cells.coords still lists those points
            bad = check_band_at(f3, self.cells.coords, self.cells.n_support, lower, upper, self.cells.threaded)
        else:
            bad = check_band(f3, lower, upper)
        if bad >= 0:
            value = f3.flat[bad]
            what = (
                "non-finite f"
                if not np.isfinite(value)
                else f"f = {value:.4g} outside [{self.checks.f_lower}, {self.checks.f_upper}]"
            )
            point = tuple(int(v) for v in np.unravel_index(bad, f3.shape)[: self.cells.geometry.dim])
            raise SimulationFailed(f"{what} at grid point {point}", n, n * self.cells.dt)

    def _record_field(self, state, f3, n):
        summary = field_summary(f3, self.cells.geometry.shape, self._inv_dx2, self.D, self._volume)
        energy = summary[1]
        if self.energy_limit is None:
            self.energy_limit = self.checks.energy_growth * max(abs(energy), 1.0)
        elif energy > self.energy_limit:
            raise SimulationFailed(f"energy {energy:.4g} grew past {self.energy_limit:.4g}", n, n * self.cells.dt)
        self.recorder.record_field(state.data[0], state.data[1], summary, self.cells.n_positive)

    def finalize(self, info=None) -> None:
        pass
