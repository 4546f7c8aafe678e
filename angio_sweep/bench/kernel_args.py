"""What the kernels' argument forms cost: ``angio-sweep bench --kernel-args``.

- ``cell_step`` takes its run-fixed inputs packed in three arrays (``cell_kernels.step_arrays``);
  the positional form of the same compiled body (``_cell_step_body``, 19 arguments) is
  timed beside it, in one process, on the tumour scene's 20 cells and a 256 x 256 f:
  numba checks every argument's type on each call from Python, so the difference is
  the boundary's cost alone.
- ``semi_implicit_step`` is plain Python and reads its settings from two records (the
  support and a ``FieldStep``): the bench times those attribute reads against a whole
  256 x 256 step.
"""

from __future__ import annotations

import time

import numpy as np

from ..api import resolve_scene
from ..model.cell_kernels import _cell_step_body, cell_step
from ..model.cells import GridGeometry, as3d
from ..model.field_kernels import FieldStep
from ..model.solvers import _StaticSupport
from ..simulation.simulate import build_cells


def _per_call(fn, calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t0) / calls


def bench_cell_step(calls: int = 20000, rounds: int = 5) -> dict:
    config = resolve_scene("tumour", grid={"shape": [256, 256]}, time={"t_end": 1.0}, params={"noise": 0.0})
    geometry = GridGeometry.from_bounds(config.grid.domain, config.grid.shape)
    cells = build_cells(config, geometry)
    f3 = as3d(np.ones(tuple(config.grid.shape)))
    x0, q0 = cells.x.copy(), cells.q.copy()
    xi = np.zeros_like(cells.x)
    g, geom, codes, prm = cells.geometry, cells._geom, cells._codes, cells._step_prm

    def packed():
        cell_step(cells.x, cells.q, cells.zeta, xi, cells.velocity, f3, geom, codes, prm, cells.vegf_prm)

    def positional():
        _cell_step_body(
            cells.x,
            cells.q,
            cells.zeta,
            xi,
            f3,
            g.shape,
            g.lo,
            g.dx,
            cells.dom_lo,
            cells.dom_hi,
            prm,
            cells.vegf_kind,
            cells.vegf_prm,
            cells.boundary,
            cells.dt,
            cells.noise.decay,
            cells.noise.scale,
            cells.velocity,
            cells.space_order,
        )

    packed(), positional()  # compiled
    times = {"packed": [], "positional": []}
    for _ in range(rounds):
        for name, fn in (("packed", packed), ("positional", positional)):
            cells.x[:], cells.q[:] = x0, q0
            times[name].append(_per_call(fn, calls))
    return {k: float(np.median(v)) for k, v in times.items()}


def bench_step_records(calls: int = 200000) -> dict:
    """The attribute reads of semi_implicit_step's two records, timed alone (per step)."""

    g = GridGeometry.from_bounds([[0.0, 50.0], [-25.0, 25.0]], [256, 256])
    stencil = _StaticSupport(16)
    stencil.support, stencil.n_support, stencil.n_ring, stencil.n_halo = np.zeros(1, np.int64), 1, 1, 1
    step = FieldStep(g.shape, g.inv_dx2, 1.0, 1.0, 10.0, 0.002, 0.1, 1e-6, 2000, True, None)

    def reads():
        _ = (
            stencil.support,
            stencil.n_support,
            stencil.n_ring,
            stencil.n_halo,
            stencil.nb,
            stencil.coords,
            step.shape,
            step.inv_dx2,
            step.dt,
            step.threaded,
            step.M,
            step.D,
            step.mu,
            step.h_explicit,
            step.rtol,
            step.maxiter,
            step.preconditioner,
        )

    return {"record_reads": _per_call(reads, calls)}


def report(cell: dict, records: dict, step_ms: float | None = None) -> str:
    lines = ["== kernel argument forms, one process =="]
    diff = cell["positional"] - cell["packed"]
    lines.append(
        f"  cell_step, 20 cells: packed (10 arguments) {cell['packed'] * 1e6:.2f} us a call, positional "
        f"(19) {cell['positional'] * 1e6:.2f} us: the packed form is {diff * 1e6:+.2f} us a call cheaper"
    )
    lines.append(
        f"  semi_implicit_step's records: 17 attribute reads, {records['record_reads'] * 1e6:.2f} us a step"
        + (f" ({records['record_reads'] * 1e3 / step_ms * 100:.2f} % of a {step_ms:.2f} ms step)" if step_ms else "")
    )
    return "\n".join(lines)
