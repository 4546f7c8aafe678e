"""Swap the H deposition of CellSystem.update_h for a study (no package change needed)."""

from __future__ import annotations

import contextlib

from deposition import make_update_h

from angio_sweep.model import cells as cells_mod


@contextlib.contextmanager
def deposition(kind: str):
    if kind == "point":
        yield
        return
    orig_init = cells_mod.CellSystem.__init__
    orig_update = cells_mod.update_h

    def init(self, *a, **k):
        orig_init(self, *a, **k)
        self._dep_update = make_update_h(kind, self.dom_lo, self.dom_hi)

    def update_h(self, h3):
        self._mark += 1
        g = self.geometry
        self.n_support = self._dep_update(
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
        )
        self._positive = self.n_support
        if self.whole_grid:
            self._use_whole_grid()
        if not self.stencil:
            return
        self.n_ring, self.n_halo = cells_mod.support_stencil(
            self.support,
            self.n_support,
            g.shape,
            self._stamp,
            self._mark,
            cells_mod.STAMP_LAYER2,
            self.ring,
            self._local,
            self.nb,
            self.coords,
        )

    orig_method = cells_mod.CellSystem.update_h
    cells_mod.CellSystem.__init__ = init
    cells_mod.CellSystem.update_h = update_h
    try:
        yield
    finally:
        cells_mod.CellSystem.__init__ = orig_init
        cells_mod.CellSystem.update_h = orig_method
        cells_mod.update_h = orig_update
