"""The py-pde tracker that couples cells and field, and the run's recorder.

py-pde's Controller calls ``CellTracker.handle`` once at t = 0, after every
step of size dt, and once more at the end time. At step n the state holds
f^n; the tracker records what is due, checks f for blow-up, then advances the
cells to x^{n+1} (using f^n) and writes H^{n+1} into the state, so that the
solver's next step computes f^{n+1} with H^{n+1}: the order of eqs 3.1-3.4.
The extra call at the end time only records: it never takes a step.
"""

from __future__ import annotations

import numpy as np
from pde.trackers.base import TrackerBase
from pde.trackers.interrupts import ConstantInterrupts

from .cells import CellSystem, as3d
from .field_kernels import check_band, check_band_at, field_summary
from .solvers import SimulationFailed


class Recorder:
    """Preallocated snapshots of fields, cells and diagnostics."""

    def __init__(self, n_steps: int, field_every: int, cell_every: int, field_shape, n_cells: int, dim: int,
                 save_h: bool):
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
        for key, val in zip(("mass", "energy", "f_min", "f_max", "h_max", "n_support"),
                            (mass, energy, fmin, fmax, float(h.max()), n_support)):
            self.diag[key][k] = val
        self.n_field += 1

    def record_cells(self, cells: CellSystem, f3):
        k = self.n_cell
        self.x[k], self.q[k], self.v[k] = cells.x, cells.q, cells.velocity_at(f3)
        self.n_cell += 1


class CellTracker(TrackerBase):
    """Advances the cells one step per dt and keeps H in the state current."""

    name = "angio-cells"

    def __init__(self, cells: CellSystem, n_steps: int, recorder: Recorder, checks, D: float, progress=None,
                 support_only: bool = False):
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
        self.cells.update_h(h3)

    def _check(self, f3, n):
        if n % self.checks.check_every and n != self.n_steps:
            return
        lower, upper = self.checks.f_lower, self.checks.f_upper
        if self.support_only and n != self.n_steps:
            # the last step changed f only where H^n > 0: cells.coords still lists those points
            bad = check_band_at(f3, self.cells.coords, self.cells.n_support, lower, upper)
        else:
            bad = check_band(f3, lower, upper)
        if bad >= 0:
            value = f3.flat[bad]
            what = "non-finite f" if not np.isfinite(value) else f"f = {value:.4g} outside [{self.checks.f_lower}, {self.checks.f_upper}]"
            point = tuple(int(v) for v in np.unravel_index(bad, f3.shape)[: self.cells.geometry.dim])
            raise SimulationFailed(f"{what} at grid point {point}", n, n * self.cells.dt)

    def _record_field(self, state, f3, n):
        summary = field_summary(f3, self.cells.geometry.shape, self._inv_dx2, self.D, self._volume)
        energy = summary[1]
        if self.energy_limit is None:
            self.energy_limit = self.checks.energy_growth * max(abs(energy), 1.0)
        elif energy > self.energy_limit:
            raise SimulationFailed(f"energy {energy:.4g} grew past {self.energy_limit:.4g}", n, n * self.cells.dt)
        self.recorder.record_field(state.data[0], state.data[1], summary, self.cells.n_support)

    def finalize(self, info=None) -> None:
        pass
