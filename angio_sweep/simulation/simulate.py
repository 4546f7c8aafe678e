"""Run one fully resolved configuration: ``run(config) -> xarray.Dataset``.

Builds the grid, the cells, the py-pde PDE, the chosen solver and the cell
tracker, runs py-pde's Controller, and returns the labelled dataset. Nothing is
global: every input is in the RunConfig. A run that blows up returns a dataset
with ``status = "failed"``, the step, time and reason, and only the snapshots
recorded before the failure (never non-finite values).
"""

from __future__ import annotations

import contextlib
import datetime
import logging
import time
import traceback

import numpy as np
import pde

from ..config.schema import RunConfig
from ..config.steppers import (
    EXPLICIT_SOLVERS,
    FIXED_POINT_SOLVERS,
    LIMITED_SOLVERS,
    SOLVER_TEXT,
    PointwiseStepper,
    PyPdeStepper,
    SemiImplicitStepper,
    field_dt_limit,
    h_tol_of,
)
from ..model.cell_kernels import VEGF_LINEAR, VEGF_NONE
from ..model.cells import CellSystem, GridGeometry, NoiseSource
from ..model.compile_watch import CompileWatch
from ..model.coupling import CellTracker, Recorder
from ..model.pde import FibronectinPDE, make_state
from ..model.solvers import PointwiseExactSolver, SemiImplicitSolver, SimulationFailed
from .dataset import build_dataset
from .inputs import initial_cells, rng_streams, vegf_code
from .pypde_trackers import as_trackers

_logger = logging.getLogger(__name__)


@contextlib.contextmanager
def _quiet_pypde_controller():
    """py-pde warns when trackers take longer than the solver; here the tracker
    advancing the cells and H is meant to do much of the work."""
    logger = logging.getLogger("pde.solvers.controller")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def _steps_per(interval: float, dt: float, key: str) -> int:
    ratio = interval / dt
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ValueError(f"output.{key} = {interval} must be a whole multiple of time.dt = {dt}")
    return int(round(ratio))


def build_cells(config: RunConfig, geometry: GridGeometry, support_margin: float | None = None) -> CellSystem:
    """The configuration's cells on ``geometry``; ``support_margin`` pads their support (None: the package's
    ``cells.SUPPORT_MARGIN``; benchmarks vary it)."""
    init_rng, noise_rng = rng_streams(config.seed)
    x0, q0 = initial_cells(config, init_rng)
    p = config.params
    noise = NoiseSource(
        config.noise.kind,
        p.noise,
        p.alpha,
        config.time.dt,
        noise_rng,
        x0.shape,
        dt_ref=config.noise.dt_ref,
        dt_path=config.noise.dt_path,
    )
    kind, vprm = vegf_code(config.vegf)
    reductions = config.reductions
    if not reductions.vanishing_terms:
        noise.off = False  # draw (and multiply by the zero amplitude) even so
        if kind == VEGF_NONE:  # evaluate c = 0 as a zero linear profile
            kind, vprm = VEGF_LINEAR, np.zeros(1 + config.dim)
    h_tol = h_tol_of(config.stepper)
    return CellSystem(
        x0,
        q0,
        p.model_dump(),
        geometry,
        config.grid.domain,
        kind,
        vprm,
        config.cells.boundary,
        config.time.dt,
        noise,
        h_tol,
        stencil=not isinstance(config.stepper, PointwiseStepper),
        h_cutoff=reductions.h_cutoff,
        whole_grid=not reductions.field_region,
        space_order=config.stepper.space_order,
        support_margin=support_margin,
        time_order=getattr(config.stepper, "time_order", 1),
    )


def make_solver(config: RunConfig, field_pde: FibronectinPDE, cells: CellSystem):
    """The py-pde solver and its field time step."""
    stepper = config.stepper
    dt = config.time.dt
    if isinstance(stepper, SemiImplicitStepper):
        return SemiImplicitSolver(
            field_pde,
            cells=cells,
            rtol=stepper.cg_rtol,
            maxiter=stepper.cg_maxiter,
            explicit_safety=stepper.explicit_safety,
            preconditioner=stepper.preconditioner,
            initial_guess=stepper.cg_initial_guess,
            mg_rebuild_every=stepper.mg_rebuild_every,
            mg_degree=stepper.mg_degree,
            time_order=stepper.time_order,
        ), dt
    if isinstance(stepper, PointwiseStepper):
        return PointwiseExactSolver(field_pde, cells=cells), dt
    if isinstance(stepper, PyPdeStepper):
        kwargs = {"backend": stepper.backend}
        if stepper.adaptive:
            kwargs["adaptive"] = True
        if stepper.solver in FIXED_POINT_SOLVERS:
            kwargs.update(maxiter=stepper.maxiter, maxerror=stepper.maxerror)
        return pde.solvers.base.SolverBase.from_name(stepper.solver, field_pde, **kwargs), dt / stepper.substeps
    raise TypeError(f"unknown stepper {stepper!r}")


def pypde_limit_text(config: RunConfig) -> str:
    """Where a py-pde solver's field dt stands against its limit at H = 1 (``config.field_dt_limit``)."""
    stepper = config.stepper
    field_dt = config.time.dt / stepper.substeps
    text = f"field dt = {field_dt:.3g}" + (
        f" ({config.time.dt:g} / {stepper.substeps} substeps)" if stepper.substeps > 1 else ""
    )
    if stepper.solver not in LIMITED_SOLVERS or stepper.adaptive:
        return text
    p = config.params
    limit = field_dt_limit(stepper.solver, config.grid.spacing, p.D, p.M, p.mu, stepper.space_order)
    if not np.isfinite(limit):
        return text
    what = "stability limit" if stepper.solver in EXPLICIT_SOLVERS else "fixed-point limit"
    return text + f", {field_dt / limit:.3g} x its {what} {limit:.3g} at H = 1"


def _pypde_failure(config: RunConfig, err: Exception, step: int) -> SimulationFailed:
    """A py-pde fixed-point solver's ConvergenceError as a failure saying which solver, where and at what dt."""
    stepper = config.stepper
    dt = config.time.dt
    within = f" within the {stepper.substeps} field steps of" if stepper.substeps > 1 else " at"
    return SimulationFailed(
        f"{SOLVER_TEXT[stepper.solver]}: fixed-point iteration did not converge in {stepper.maxiter} iterations "
        f"(maxerror {stepper.maxerror:g}){within} step {step} ({pypde_limit_text(config)}; py-pde: {err})",
        step,
        step * dt,
    )


def run(config: RunConfig, *, initial_field: np.ndarray | None = None, progress=None, trackers=()) -> xarray.Dataset:  # noqa: F821
    """Simulate ``config`` and return its labelled dataset (status completed or failed).

    ``initial_field`` replaces f = 1 (an API-only option: the dataset records it
    as ``initial_field = "custom"``). ``progress(step, n_steps)`` is called every step.
    ``trackers``: py-pde trackers (objects, registered names or ``pypde_trackers.TrackerSpec``)
    run after the cell tracker (``pypde_trackers``).
    """
    with CompileWatch() as compilation:
        return _run(config, initial_field, progress, compilation, trackers)


def _run(config: RunConfig, initial_field, progress, compilation: CompileWatch, trackers=()):
    started = datetime.datetime.now(datetime.UTC)
    wall0 = time.perf_counter()
    geometry = GridGeometry.from_bounds(config.grid.domain, config.grid.shape)
    grid = pde.CartesianGrid(config.grid.domain, config.grid.shape)
    n_steps = config.time.steps
    dt = config.time.dt
    recorder = Recorder(
        n_steps,
        _steps_per(config.output.field_interval, dt, "field_interval"),
        _steps_per(config.output.cell_interval, dt, "cell_interval"),
        tuple(config.grid.shape),
        config.cells.count,
        config.dim,
        save_h="H" in config.output.fields,
    )
    cells = build_cells(config, geometry)
    p = config.params
    field_pde = FibronectinPDE(D=p.D, M=p.M, mu=p.mu, space_order=config.stepper.space_order)
    f0 = 1.0 if initial_field is None else np.asarray(initial_field, float)
    state = make_state(grid, f0, 0.0)
    solver, field_dt = make_solver(config, field_pde, cells)
    tracker = CellTracker(
        cells,
        n_steps,
        recorder,
        config.checks,
        p.D,
        progress=progress,
        support_only=isinstance(solver, (SemiImplicitSolver, PointwiseExactSolver)),
    )
    status = {"status": "completed", "failure_reason": "", "failure_step": -1, "failure_time": np.nan}
    extra = as_trackers(trackers)  # after the cell tracker: it steps the cells and keeps H current first
    controller = pde.Controller(solver, t_range=config.time.t_end, tracker=[tracker, *extra])
    try:
        # blow-ups are detected by the tracker, not by warnings
        with np.errstate(all="ignore"), _quiet_pypde_controller():
            controller.run(state, dt=field_dt)
        if cells.steps != n_steps:
            stop = controller.info.get("stop_reason", "") if extra else ""
            by = (
                f"stopped by a py-pde tracker ({stop}) after {cells.steps} of {n_steps} steps"
                if stop
                else f"took {cells.steps} cell steps instead of {n_steps}"
            )
            raise SimulationFailed(by, cells.steps, cells.steps * dt)
    except pde.solvers.base.ConvergenceError as err:
        failure = _pypde_failure(config, err, cells.steps)  # the field steps that failed lead to this cell step
        status.update(status="failed", failure_reason=failure.reason, failure_step=failure.step, failure_time=failure.t)
    except SimulationFailed as err:
        status.update(
            status="failed",
            failure_reason=err.reason,
            failure_step=err.step if err.step is not None else cells.steps,
            failure_time=err.t if err.t is not None else cells.steps * dt,
        )
    except Exception as err:  # noqa: BLE001 - any solver error is a failed run, recorded with its reason
        _logger.debug("run failed", exc_info=True)
        status.update(
            status="failed",
            failure_reason=f"{type(err).__name__}: {err}",
            failure_step=cells.steps,
            failure_time=cells.steps * dt,
        )
        status["traceback"] = traceback.format_exc(limit=5)
    if (
        status["status"] == "failed"
        and isinstance(config.stepper, PyPdeStepper)
        and "fixed-point" not in status["failure_reason"]
    ):
        status["failure_reason"] += f" (py-pde {SOLVER_TEXT[config.stepper.solver]}, {pypde_limit_text(config)})"
    wall = time.perf_counter() - wall0
    profiler = controller.info.get("profiler", {}) if hasattr(controller, "info") else {}
    run_info = {
        **status,
        "started": started.isoformat(),
        "wall_time": wall,
        "steps_taken": cells.steps,
        "solver_time": float(profiler.get("solver", np.nan)),
        "tracker_time": float(profiler.get("tracker", np.nan)),
        # numba's compilation and cache loads over the whole run, the lazy ones within the steps included
        "compile_time": compilation.seconds(),
        # py-pde's set-up before step 0: the trackers' initialisation and the stepper's construction
        "setup_time": float(profiler.get("compilation", np.nan)),
        "solver_info": {k: v for k, v in solver.info.items() if isinstance(v, (int, float, str, bool))},
        "initial_field": "uniform 1" if initial_field is None else "custom",
    }
    return build_dataset(config, recorder, cells, geometry, run_info)
