"""Compiled kernels for the fibronectin field: the rates, the restricted semi-implicit step, diagnostics.

Grids are 3-D arrays (see ``stencil``). The semi-implicit step of eq. 3.4,

    (f1 - f0)/dt = H1 [ M L(w'(f0) - D L f1) - mu f1 ],

is solved for the increment d = f1 - f0 on the points where H1 > 0 (the
"support": within the cut-off radius of a cell). Dividing by H1 gives

    (1/H1 + dt (M D L^2 + mu)) d = dt [ M L(w'(f0) - D L f0) - mu f0 ]

which is symmetric positive definite; it is solved by preconditioned conjugate
gradients (``cg``) with d = 0 off the support, and by explicit Euler where H1 is
below the explicit stability limit.

The operator and the support's stencil are in ``stencil``, the system on the
implicit set in ``implicit_system``, its solves in ``cg`` (and the multigrid
V-cycle in ``vcycle``, its set-up in ``multigrid``), H and its support in
``kernel_h``; how a kernel is compiled twice (serial and threaded) is in ``compiled``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numba import get_num_threads, prange

from .cg import (
    NO_HISTORY,
    _solve_implicit,
    _solve_implicit_mg,
    _solve_implicit_mg_threaded,
    _solve_implicit_threaded,
    _store_history,
    _store_history_threaded,
)
from .compiled import THREADED_MIN_POINTS  # noqa: F401 - where callers look for it
from .compiled import compiled_as as _compiled_as
from .compiled import jit as _jit
from .compiled import jit_threaded as _jit_threaded
from .compiled import threads_for as _on_threads
from .stencil import _compact_laplace, laplace4_at, laplace_order_at, order_of

# --- rates --------------------------------------------------------------------------


@_jit
def w_prime(f):
    return 2.0 * f * (f - 1.0) * (2.0 * f - 1.0)


def _rate_without_h_source(f, n_support, n_ring, n_halo, nb, coords, inv_dx2, D, M, mu, out):
    """out[m] = M L(w'(f) - D L f) - mu f at support point m (compact indices)."""
    fc = np.empty(n_halo)
    for m in prange(n_halo):
        fc[m] = f[coords[m, 0], coords[m, 1], coords[m, 2]]
    chem = np.zeros(n_halo)
    for m in prange(n_ring):
        chem[m] = w_prime(fc[m]) - D * _compact_laplace(fc, nb, inv_dx2, m)
    for m in prange(n_support):
        out[m] = M * _compact_laplace(chem, nb, inv_dx2, m) - mu * fc[m]


@_jit
def full_rate(f, h, shape, inv_dx2, D, M, mu, chem, out, order=2):
    """H (M L(w'(f) - D L f) - mu f) on the whole 3-D grid (L of ``order``), for explicit use and tests."""
    for i in range(shape[0]):
        for j in range(shape[1]):
            for k in range(shape[2]):
                chem[i, j, k] = w_prime(f[i, j, k]) - D * laplace_order_at(f, i, j, k, shape, inv_dx2, order)
    for i in range(shape[0]):
        for j in range(shape[1]):
            for k in range(shape[2]):
                out[i, j, k] = h[i, j, k] * (
                    M * laplace_order_at(chem, i, j, k, shape, inv_dx2, order) - mu * f[i, j, k]
                )


# --- the restricted semi-implicit step ----------------------------------------------


NO_FORCING = np.zeros((0, 0, 0))
NO_INCREMENTS = np.zeros(0)


@dataclass(frozen=True, slots=True)
class FieldStep:
    """What every semi-implicit step of a run shares, built once per run: grid, coefficients, solve settings.

    ``shape`` and ``inv_dx2`` are the 3-D grid's (``cells.GridGeometry``); ``h_explicit``
    the H below which the step is explicit Euler (see ``solvers.explicit_h_limit``; 0:
    implicit wherever H > 0); ``rtol`` and ``maxiter`` CG's relative residual and
    iteration cap. ``threaded`` runs CG on numba's threads (when numba has more than
    one) when the implicit set has at least THREADED_MIN_POINTS points (the same
    iterates up to summation order), and the explicit part when the support has (the
    same numbers). ``preconditioner``: None for Jacobi, or a
    ``multigrid.MultigridPreconditioner`` (a V-cycle per CG iteration; it keeps its
    coarse levels between steps and falls back to Jacobi on implicit sets below its
    ``min_points``).
    """

    shape: np.ndarray
    inv_dx2: np.ndarray
    D: float
    M: float
    mu: float
    dt: float
    h_explicit: float = 0.0
    rtol: float = 1e-6
    maxiter: int = 2000
    threaded: bool = False
    preconditioner: object = None


def semi_implicit_step(
    f, h, stencil, step: FieldStep, history=NO_HISTORY, forcing=NO_FORCING, report=None, memory=None
):
    """Advance 3-D ``f`` in place by one step of eq. 3.4 on the support of H.

    ``stencil`` is the support with its compact stencil (``stencil.SupportStencil``: a
    ``cells.CellSystem`` or ``solvers._StaticSupport``); its table's width gives the
    Laplacian's order. ``step`` holds the run's settings (``FieldStep``). Where H <=
    ``step.h_explicit`` the step is explicit Euler, d = dt H R(f^n), which is stable
    there when h_explicit is below the explicit limit; elsewhere d solves the SPD
    system of eq. 3.4 with the explicit increments as known neighbour values. The
    support may include points with H = 0 (they do not change). ``forcing`` (3-D, or
    size 0) adds dt S where H > 0, for manufactured solutions. ``history`` (a
    ``GuessHistory``, or ``NO_HISTORY`` for a cold start) holds the increments of the
    last steps: CG starts from their prediction (see ``GUESS_DEPTH``), and this step's
    increments (on the whole support, explicit and implicit) replace the oldest.
    ``report`` (a dict, optional) gets ``threads`` (numba's thread count) when CG ran on
    the threads, and ``preconditioner`` ("jacobi" or "multigrid", for this step) when it
    solved anything. ``memory`` (a ``second_order.StepMemory``, or None for the
    first-order step) makes every step after its first the BDF2 step of
    ``second_order`` and keeps this step's increments for the next. Returns the CG
    iteration count, or -1 if CG did not reach ``step.rtol`` (relative residual)
    within ``step.maxiter`` iterations.

    Plain Python on purpose: the threaded solver is called from here, not from
    compiled code, because numba's disk cache can crash loading a cached
    function that calls a ``parallel=True`` one (seen with numba 0.68). Its two
    records cost a dozen attribute reads a step (``angio-sweep bench --kernel-args``).
    """
    support, n_support, n_ring, n_halo = stencil.support, stencil.n_support, stencil.n_ring, stencil.n_halo
    if n_support == 0:
        if memory is not None:
            memory.store(NO_INCREMENTS, support, 0)
        return 0
    nb, coords = stencil.nb, stencil.coords
    shape, inv_dx2, dt, threaded = step.shape, step.inv_dx2, step.dt, step.threaded
    bdf2 = memory is not None and memory.started
    if bdf2:
        dt = dt * memory.DT_FACTOR  # the BDF2 system is the first-order one at 2 dt / 3
    coef_l2, coef_id = dt * step.M * step.D, dt * step.mu
    explicit_on_threads = _on_threads(threaded, n_support) > 1
    if bdf2:
        b, inv_h, delta, implicit, n_implicit = memory.explicit_part(explicit_on_threads)(
            f,
            h,
            memory.increment3,
            n_support,
            n_ring,
            n_halo,
            nb,
            coords,
            inv_dx2,
            step.D,
            step.M,
            step.mu,
            dt,
            step.h_explicit,
            forcing,
        )
    else:
        explicit_part = _explicit_part_threaded if explicit_on_threads else _explicit_part
        b, inv_h, delta, implicit, n_implicit = explicit_part(
            f, h, n_support, n_ring, n_halo, nb, coords, inv_dx2, step.D, step.M, step.mu, dt, step.h_explicit, forcing
        )
    if report is not None:
        report.pop("preconditioner", None)  # set again below if this step solves anything
    iterations = 0
    if n_implicit > 0:
        on_threads = _on_threads(threaded, n_implicit) > 1
        if on_threads and report is not None:
            report["threads"] = get_num_threads()
        preconditioner = step.preconditioner
        hier = None
        if preconditioner is not None:
            hier = preconditioner.hierarchy(
                implicit, n_implicit, coords, inv_h, coef_id, shape, inv_dx2, coef_l2, order_of(nb)
            )
        if report is not None:
            report["preconditioner"] = "jacobi" if hier is None else "multigrid"
        if hier is None:
            solve = _solve_implicit_threaded if on_threads else _solve_implicit
            iterations = solve(
                delta,
                b,
                implicit,
                n_implicit,
                support,
                n_halo,
                nb,
                coords,
                shape,
                inv_dx2,
                inv_h,
                coef_l2,
                coef_id,
                step.rtol,
                step.maxiter,
                history.planes,
                history.order,
            )
        else:
            solve = _solve_implicit_mg_threaded if on_threads else _solve_implicit_mg
            iterations, orphans = solve(
                delta,
                b,
                implicit,
                n_implicit,
                support,
                n_halo,
                nb,
                coords,
                shape,
                inv_dx2,
                inv_h,
                coef_l2,
                coef_id,
                step.rtol,
                step.maxiter,
                history.planes,
                history.order,
                hier,
            )
            preconditioner.observe(n_implicit, orphans, iterations)
    add = _add_implicit_increment_threaded if _on_threads(threaded, n_implicit) > 1 else _add_implicit_increment
    add(f, delta, implicit, n_implicit, coords)
    if history.depth > 0:
        history.rotate()
        store = _store_history_threaded if _on_threads(threaded, n_support) > 1 else _store_history
        store(delta, support, n_support, history.planes[history.order[0]])
    if memory is not None:
        memory.store(delta, support, n_support)
    return iterations


def _explicit_part_source(f, h, n_support, n_ring, n_halo, nb, coords, inv_dx2, D, M, mu, dt, h_explicit, forcing):
    """Right-hand side dt R(f^n) (divided by H), 1/H, the explicit increments and the implicit set.

    Also adds the explicit increments to ``f`` (the implicit ones follow the solve).
    Compiled twice (serial and threaded, below): every pass but the compaction of
    the implicit set is a loop over independent points, so both give the same numbers.
    """
    b = np.empty(n_support)
    rate_without_h(f, n_support, n_ring, n_halo, nb, coords, inv_dx2, D, M, mu, b)
    inv_h = np.empty(n_support)
    delta = np.zeros(n_halo)
    for m in prange(n_support):
        i, j, k = coords[m, 0], coords[m, 1], coords[m, 2]
        hv = h[i, j, k]
        inv_h[m] = 1.0 / hv if hv > 0.0 else 0.0  # used on the implicit set only, where H > 0
        b[m] *= dt
        if forcing.size > 0 and hv > 0.0:
            b[m] += dt * forcing[i, j, k] * inv_h[m]
        if hv <= h_explicit:
            delta[m] = hv * b[m]
            f[i, j, k] += delta[m]  # f^n is no longer read (the rates are computed): saves a pass later
    implicit = np.empty(n_support, np.int64)
    n_implicit = 0
    for m in range(n_support):
        if h[coords[m, 0], coords[m, 1], coords[m, 2]] > h_explicit:
            implicit[n_implicit] = m
            n_implicit += 1
    return b, inv_h, delta, implicit, n_implicit


def _add_implicit_increment_source(f, delta, implicit, n_implicit, coords):
    """f += d on the implicit set (_explicit_part has added the explicit increments)."""
    for t in prange(n_implicit):
        m = implicit[t]
        f[coords[m, 0], coords[m, 1], coords[m, 2]] += delta[m]


rate_without_h = _compiled_as(_rate_without_h_source, "rate_without_h", _jit)


_rate_without_h_inline = _compiled_as(_rate_without_h_source, "_rate_without_h_inline", nb.njit(inline="always"))


_explicit_part = _compiled_as(_explicit_part_source, "_explicit_part", _jit)


_explicit_part_threaded = _compiled_as(
    _explicit_part_source, "_explicit_part_threaded", _jit_threaded, {"rate_without_h": _rate_without_h_inline}
)


_add_implicit_increment = _compiled_as(_add_implicit_increment_source, "_add_implicit_increment", _jit)


_add_implicit_increment_threaded = _compiled_as(
    _add_implicit_increment_source, "_add_implicit_increment_threaded", _jit_threaded
)


@_jit
def pointwise_exact_step(f, h, n_support, coords, mu, dt):
    """M = 0: f <- f exp(-mu H dt), the exact solution of df/dt = -mu H f over a step."""
    for m in range(n_support):
        i, j, k = coords[m, 0], coords[m, 1], coords[m, 2]
        f[i, j, k] *= np.exp(-mu * h[i, j, k] * dt)


# --- diagnostics and blow-up checks -------------------------------------------------


@_jit
def field_summary(f, shape, inv_dx2, D, cell_volume, order=2):
    """(mass, energy, min, max, all finite) of 3-D ``f``.

    The energy sum_p w(f_p) dV - D/2 sum_p f_p (L f)_p dV is the discrete functional
    whose variation is dV (w'(f) - D L f), i.e. the Lyapunov functional of the
    discrete Cahn-Hilliard flow with the Laplacian L of ``order``. For order 2 its
    gradient part is summed over faces, D/2 sum_faces ((f_q - f_p)/dx)^2 dV (the same
    value: summation by parts with the mirror ghosts).
    """
    mass = 0.0
    bulk = 0.0
    grad = 0.0
    fmin = np.inf
    fmax = -np.inf
    finite = True
    for i in range(shape[0]):
        for j in range(shape[1]):
            for k in range(shape[2]):
                v = f[i, j, k]
                if not np.isfinite(v):
                    finite = False
                    continue
                mass += v
                bulk += v * v * (1.0 - v) * (1.0 - v)
                fmin = min(fmin, v)
                fmax = max(fmax, v)
                if order != 2:
                    grad -= v * laplace4_at(f, i, j, k, shape, inv_dx2)
                    continue
                if i < shape[0] - 1:
                    g = f[i + 1, j, k] - v
                    grad += g * g * inv_dx2[0]
                if j < shape[1] - 1:
                    g = f[i, j + 1, k] - v
                    grad += g * g * inv_dx2[1]
                if k < shape[2] - 1:
                    g = f[i, j, k + 1] - v
                    grad += g * g * inv_dx2[2]
    return mass * cell_volume, (bulk + 0.5 * D * grad) * cell_volume, fmin, fmax, finite


@_jit
def check_band(f, lower, upper):
    """Return -1 if every value is finite and within [lower, upper], else the first bad flat index."""
    n0, n1, n2 = f.shape
    for i in range(n0):
        for j in range(n1):
            for k in range(n2):
                v = f[i, j, k]
                if not (v >= lower and v <= upper):
                    return (i * n1 + j) * n2 + k
    return -1


def _check_band_at_source(f, coords, n, lower, upper):
    """check_band on the points coords[:n] only (where a support-only solver changed f).

    The first bad point in the order of coords, also on the threads (a min reduction).
    """
    first = n
    for m in prange(n):
        v = f[coords[m, 0], coords[m, 1], coords[m, 2]]
        if not (v >= lower and v <= upper):
            first = min(first, m)
    if first == n:
        return -1
    return (coords[first, 0] * f.shape[1] + coords[first, 1]) * f.shape[2] + coords[first, 2]


check_band_at_serial = _compiled_as(_check_band_at_source, "check_band_at_serial", _jit)


_check_band_at_threaded = _compiled_as(_check_band_at_source, "_check_band_at_threaded", _jit_threaded)


def check_band_at(f, coords, n, lower, upper, threaded=False):
    """check_band on the points coords[:n]; on numba's threads when ``threaded`` and n is large."""
    check = _check_band_at_threaded if _on_threads(threaded, n) > 1 else check_band_at_serial
    return check(f, coords, n, lower, upper)
