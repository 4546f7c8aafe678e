"""The parts of one semi-implicit step under public names, so that a profiler can time each on its own.

``field_kernels.semi_implicit_step`` runs, in this order: ``explicit_part`` (explicit Euler where H is
small, the implicit set, the right-hand side), the multigrid hierarchy
(``multigrid.MultigridPreconditioner.hierarchy``), ``solve`` or ``solve_multigrid`` (CG on the implicit
set), ``add_implicit_increment`` and ``store_history`` (the increments CG's next guess is made from).
Inside a solve: ``system`` (local numbering, right-hand side, diagonal), ``fine_prolongation`` (multigrid
only), then per iteration one ``apply_system`` (the matrix-vector product) and one ``vcycle``
(multigrid). Each name is the compiled kernel the step calls (``step_parts(threaded)`` picks the serial
or threaded copy), with the step's argument order; ``bench.phases`` is their user.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cg import (
    _solve_implicit,
    _solve_implicit_mg,
    _solve_implicit_mg_threaded,
    _solve_implicit_threaded,
    _store_history,
    _store_history_threaded,
)
from .field_kernels import (
    _add_implicit_increment,
    _add_implicit_increment_threaded,
    _explicit_part,
    _explicit_part_threaded,
)
from .implicit_system import _apply_local as apply_system
from .implicit_system import _system as system
from .vcycle import _vcycle as vcycle
from .vcycle import fine_prolongation

__all__ = ["StepParts", "apply_system", "fine_prolongation", "step_parts", "system", "vcycle", "vcycle_operands"]


@dataclass(frozen=True)
class StepParts:
    """The step's kernels, serial or on numba's threads."""

    explicit_part: object
    solve: object
    solve_multigrid: object
    add_implicit_increment: object
    store_history: object


def step_parts(threaded: bool) -> StepParts:
    if threaded:
        return StepParts(
            _explicit_part_threaded,
            _solve_implicit_threaded,
            _solve_implicit_mg_threaded,
            _add_implicit_increment_threaded,
            _store_history_threaded,
        )
    return StepParts(_explicit_part, _solve_implicit, _solve_implicit_mg, _add_implicit_increment, _store_history)


def vcycle_operands(system_of_step: tuple, n_implicit: int, inv_dx2, coef_l2: float, hier, lam0: float):
    """``(fine, work)``: the fine level and the scratch arrays of ``vcycle``, from ``system``'s result, laid
    out as ``cg._solve_implicit_mg`` lays them out (``lam0``: its Gershgorin bound of D^-1 A)."""
    nbl, n_local, _, _, inv_diag, diag_id, _ = system_of_step
    n_coarse = hier.row_off[hier.n_levels]
    work = (
        np.empty(n_implicit),
        np.zeros(n_local + 1),
        np.empty(n_implicit),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.zeros(n_coarse),
        np.empty(max(n_implicit, n_coarse)),
    )
    fine = (np.zeros(n_local + 1), nbl, n_local, n_implicit, inv_dx2, diag_id, coef_l2, inv_diag, lam0)
    return fine, work
