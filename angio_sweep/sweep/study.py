"""Studies: the ``[study]`` section of an experiment file, a design over methods, dt and grid.

A study compares numerical methods on one scene; it is a sweep whose points
are its runs (a *points* design, ``plan.points_sweep``): the runner, resume,
locks, backends and ``open_sweep`` treat it like any sweep, and its tables are
analyses of the finished folder (``analysis.workprecision``,
``analysis.stability``). Two kinds:

``work-precision``: a reference (much finer dt and grid), convergence checks
of that reference, a same-grid reference per grid (the time-discretisation
error of each method is measured against it), and every method across its
dt x grid lists. ``stability``: short runs of every method on a (dt, grid)
map, to see where each stays bounded.

    [experiment]
    name = "wp-tumour"          # results go to results/<name>/
    scene = "tumour"
    seed = 0                    # optional
    description = "..."         # optional

    [params]                    # any configuration section but grid.shape, time.dt and
    noise = 0.0                 # [stepper]: those are what a study varies

    [study]
    kind = "work-precision"     # or "stability"
    times = [2.0, 10.0, 30.0]   # work-precision: error times (default: [time.t_end])
    steps = 200                 # stability: steps per run (default 200)
    budget = 1800.0             # seconds of compute per run; past it the run is recorded as failed
    vessel_threshold = 0.5      # the vessel is f < this (vessel_area error measure)

    [study.reference]           # work-precision only
    stepper = { name = "semi-implicit" }   # default: the scene's automatic stepper
    dt = 0.000125
    grid = 512                  # n (n x n on the scene's domain) or [nx, ny]
    check_dt = 0.00025          # default 2 dt: the reference one level coarser in time
    check_grid = 256            # default grid / 2: one level coarser in space
    check_each_grid = true      # also run check_dt on every method grid
    check_time = true           # false: no dt check of the reference (its time error is measured
                                # elsewhere, e.g. a grid-convergence check of a reference)

    [study.map]                 # stability only: the default (dt, grid) lists
    dt = [1e-5, 1e-4, 1e-3]
    grid = [64, 128, 256]

    [[study.method]]            # one per method; the same label twice adds points to one line
    label = "semi-implicit"
    stepper = { name = "semi-implicit" }
    dt = [0.008, 0.004, 0.002]
    grid = [64, 128, 256]
    substeps = "stable"         # py-pde explicit and fixed-point solvers: the fewest substeps within the limit
    t_end = 2.0                 # optional: a shorter run (compared only at times <= t_end)
    budget = 600.0              # optional: this method's budget

    [study.charts]
    times = [30.0, 2.0]         # one work-precision chart per time (default: all times)
    measures = ["field_l2", "cells_rms"]

Everything is checked before anything runs: every run of the study is built
and validated as a RunConfig, and every problem is reported as one
ConfigError naming the file and the key (``study.method[2].dt[0]``).

Over 400 lines: each role of a study's runs (reference, its checks, grid references, methods) is planned by a function here against the same builder and the same messages; the schema is ``config.study``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

from pydantic import ValidationError

from ..config.errors import ConfigError
from ..config.messages import format_validation_error, validate_run_config
from ..config.scenes import merge_overrides
from ..config.schema import RunConfig
from ..config.steppers import LIMITED_SOLVERS, PyPdeStepper, field_dt_limit
from ..config.study import MethodSpec, StudyDocument, StudySection
from ..model.params import PARAMS
from .plan import Sweep, points_sweep, run_id

DEFAULT_STEPS = 200
POINT_DIM = "point"  # the one dimension of a study's points design


# --- the expanded study ------------------------------------------------------------------


@dataclass(frozen=True)
class StudyRun:
    """One point of a study: what it is for, and its validated configuration.

    ``role``: reference | reference-dt-check | reference-grid-check |
    grid-reference | grid-reference-dt-check | method (work-precision), map (stability).
    Several planned runs may share one configuration (then one run file).
    """

    role: str
    method: str
    dt: float
    shape: tuple[int, ...]
    t_end: float
    budget: float
    config: RunConfig
    substeps: int = 1

    @property
    def run_id(self) -> str:
        return run_id(self.config)

    @property
    def field_dt(self) -> float:
        return self.dt / self.substeps

    @property
    def dx(self) -> float:
        return min(self.config.grid.spacing)

    @property
    def grid_text(self) -> str:
        return " x ".join(map(str, self.shape))

    @property
    def coordinates(self) -> dict:
        """Its coordinates along the study's point dimension (in the manifest and in ``open_sweep``)."""
        return {
            "role": self.role,
            "method": self.method,
            "dt": self.dt,
            "grid": "x".join(map(str, self.shape)),
            "substeps": self.substeps,
            "t_end": self.t_end,
        }

    @property
    def description(self) -> str:
        return f"{self.method} ({self.role}) dt={self.dt:g} grid={self.grid_text}"


@dataclass(frozen=True)
class Study:
    """A validated study file and every run it needs, in the order they run."""

    path: Path
    text: str
    kind: str
    name: str
    scene: str
    description: str
    t_end: float
    times: tuple[float, ...]
    chart_times: tuple[float, ...]
    measures: tuple[str, ...]
    steps: int
    runs: tuple[StudyRun, ...] = field(repr=False)
    vessel_threshold: float = 0.5
    methods: tuple[str, ...] = ()
    smoke: bool = False  # [study] smoke: a pipeline check, not for conclusions

    def sweep(self) -> Sweep:
        """The study as a points design along ``point``: the runs the runner computes, with their coordinates."""
        return points_sweep(POINT_DIM, [(r.config, r.coordinates, r.description, r.budget) for r in self.runs])

    @property
    def noise_text(self) -> str:
        """Which randomness the runs see, for charts and the results file."""
        config = self.runs[0].config
        if config.params.noise == 0:
            return "noise off (params.noise = 0)"
        if config.noise.kind == "ou":
            return (
                f"OU noise (amplitude {config.params.noise:g}), one Brownian path on a lattice of "
                f"dt_path = {config.noise.dt_path:g} shared by every dt"
            )
        return f"paper noise (eq 3.5, amplitude {config.params.noise:g}): depends on dt"


# --- reading ---------------------------------------------------------------------------


def _placement_problems(document: dict) -> list[str]:
    """Keys a study sets per run: a clear word instead of a silent override."""
    problems = []
    if isinstance(document.get("grid"), dict) and "shape" in document["grid"]:
        problems.append(
            "'grid.shape': a study varies the grid: set it per method (study.method[i].grid) and in "
            "[study.reference] (grid); [grid] takes only domain here"
        )
    if isinstance(document.get("time"), dict) and "dt" in document["time"]:
        problems.append(
            "'time.dt': a study varies dt: set it per method (study.method[i].dt) and in [study.reference] (dt)"
        )
    if "stepper" in document:
        problems.append("'stepper': a study compares steppers: set one per [[study.method]] (study.method[i].stepper)")
    if "sweep" in document:
        problems.append(
            "'sweep': a study is a design of its own (its methods, dt and grids); remove [sweep], or "
            "put the sweep in a file of its own"
        )
    return problems


def _section(document: dict, source: str) -> StudySection:
    problems = _placement_problems(document)
    try:
        parsed = StudyDocument.model_validate({"study": document["study"]}).study
    except ValidationError as err:
        raise ConfigError(problems + format_validation_error(err, StudyDocument), source) from None
    if problems:
        raise ConfigError(problems, source)
    return parsed


# --- expansion into runs ---------------------------------------------------------------


def _shape(grid, dim: int) -> tuple[int, ...]:
    return tuple(grid) if isinstance(grid, list) else (grid,) * dim


def _interval(times) -> float:
    """The largest interval of which every time is a whole multiple (exact on decimals)."""
    fractions = [Fraction(repr(float(t))) for t in times]
    num = 0
    den = 1
    for f in fractions:
        den = den * f.denominator // math.gcd(den, f.denominator)
    for f in fractions:
        num = math.gcd(num, int(f * den))
    return num / den


class _Builder:
    """Builds and validates each run's RunConfig, collecting problems by key."""

    def __init__(self, doc: StudySection, base: dict, source: str, file_output: dict | None):
        self.doc = doc
        self.source = source
        self.problems: list[str] = []
        self.base = base
        self.file_output = file_output
        self.dim = len(self.base["grid"]["domain"])
        self.t_end = float(self.base["time"]["t_end"])

    def config(self, where: str, stepper: dict, dt: float, shape, t_end: float, output=None) -> RunConfig | None:
        data = merge_overrides(
            self.base, {"stepper": stepper, "grid": {"shape": list(shape)}, "time": {"t_end": t_end, "dt": dt}}
        )
        if output:
            data = merge_overrides(data, {"output": output})
        try:
            config = validate_run_config(data)
        except ConfigError as err:
            self.problems.extend(f"{where}: {p}" for p in err.problems)
            return None
        if config.noise.kind == "ou" and config.params.noise != 0:
            ratio = dt / config.noise.dt_path
            if abs(ratio - round(ratio)) > 1e-9 * max(ratio, 1) or round(ratio) < 1:
                self.problems.append(
                    f"{where}: dt = {dt:g} must be a whole multiple of noise.dt_path = "
                    f"{config.noise.dt_path:g} (so that every dt sees one Brownian path)"
                )
                return None
        return config

    def substeps(self, where: str, spec, stepper: dict, dt: float, shape) -> int:
        """An integer, or "stable": the fewest substeps that keep a py-pde solver within its limit.

        The limit is ``config.field_dt_limit`` (the guaranteed bound at H = 1):
        for explicit solvers the one RunConfig validation enforces without
        ``allow_unstable``, for implicit and Crank-Nicolson where their
        fixed-point iteration converges.
        """
        if spec is None:
            return 1
        if stepper.get("name") != "pypde":
            self.problems.append(f"'{where}.substeps': applies to py-pde steppers (stepper.name = \"pypde\") only")
            return 1
        if spec != "stable":
            return int(spec)
        solver = stepper.get("solver", "euler")
        if solver not in LIMITED_SOLVERS or stepper.get("adaptive", False):
            self.problems.append(
                f"'{where}.substeps': \"stable\" applies to fixed-step solvers with a dt limit "
                f"({', '.join(LIMITED_SOLVERS)}), got solver '{solver}'"
                + (" with adaptive = true" if stepper.get("adaptive") else "")
                + "; give an integer"
            )
            return 1
        params = self.base.get("params") or {}
        get = lambda k: float(params.get(k, PARAMS[k].default))  # noqa: E731
        spacing = [(hi - lo) / n for (lo, hi), n in zip(self.base["grid"]["domain"], shape)]
        order = int(stepper.get("space_order", PyPdeStepper.model_fields["space_order"].default))
        dt_max = field_dt_limit(solver, spacing, get("D"), get("M"), get("mu"), order)
        return 1 if not math.isfinite(dt_max) else max(1, math.ceil(dt / dt_max * (1 + 1e-12)))


def _method_stepper(spec: MethodSpec, substeps: int, stability: bool) -> dict:
    stepper = dict(spec.stepper)
    if stepper.get("name") == "pypde":
        stepper["substeps"] = substeps
        if stability:  # a stability map runs explicit solvers past their limit on purpose
            stepper.setdefault("allow_unstable", True)
    return stepper


def _grid_order(shape) -> int:
    return math.prod(shape)


def _plan_reference(b: _Builder, times, output) -> list[StudyRun]:
    doc = b.doc
    ref = doc.reference
    budget = ref.budget or doc.budget
    shape = _shape(ref.grid, b.dim)
    check_dt = ref.check_dt or 2 * ref.dt
    check_shape = _shape(ref.check_grid, b.dim) if ref.check_grid is not None else tuple(max(4, n // 2) for n in shape)
    planned = []
    roles = [
        ("reference", ref.dt, shape),
        ("reference-dt-check", check_dt, shape),
        ("reference-grid-check", ref.dt, check_shape),
    ]
    if not ref.check_time:
        roles.pop(1)
    for role, dt, grid in roles:
        config = b.config(f"reference ({role}, dt = {dt:g}, grid {grid})", ref.stepper, dt, grid, b.t_end, output)
        if config is not None:
            planned.append(StudyRun(role, "reference", dt, grid, b.t_end, budget, config))
    if ref.check_time and check_dt <= ref.dt:
        b.problems.append(
            f"'study.reference.check_dt': expected a dt coarser than reference.dt = {ref.dt:g}, got {check_dt:g}"
        )
    if _grid_order(check_shape) >= _grid_order(shape):
        b.problems.append(
            f"'study.reference.check_grid': expected a grid coarser than reference.grid {list(shape)}, "
            f"got {list(check_shape)}"
        )
    return planned


def _plan_grid_references(b: _Builder, method_shapes, output) -> list[StudyRun]:
    """A same-grid reference at the reference's dt on every method grid (the reference itself on its own)."""
    ref = b.doc.reference
    budget = ref.budget or b.doc.budget
    check_dt = ref.check_dt or 2 * ref.dt
    planned = []
    for shape in method_shapes:
        roles = [("grid-reference", ref.dt)]
        if ref.check_each_grid:
            roles.append(("grid-reference-dt-check", check_dt))
        for role, dt in roles:
            config = b.config(f"reference ({role} on grid {list(shape)})", ref.stepper, dt, shape, b.t_end, output)
            if config is not None:
                planned.append(StudyRun(role, "reference", dt, shape, b.t_end, budget, config))
    return planned


def _method_points(b: _Builder, i: int, spec: MethodSpec):
    dts = spec.dt if spec.dt is not None else (b.doc.map.dt if b.doc.map else None)
    grids = spec.grid if spec.grid is not None else (b.doc.map.grid if b.doc.map else None)
    where = f"study.method[{i}] '{spec.label}'"
    if dts is None:
        b.problems.append(
            f"'study.method[{i}].dt' is required but missing"
            + (" (or give [study.map] dt)" if b.doc.kind == "stability" else "")
        )
    if grids is None:
        b.problems.append(
            f"'study.method[{i}].grid' is required but missing"
            + (" (or give [study.map] grid)" if b.doc.kind == "stability" else "")
        )
    if dts is None or grids is None:
        return where, []
    for grid in grids:
        if isinstance(grid, list) and len(grid) != b.dim:
            b.problems.append(
                f"'study.method[{i}].grid': expected {b.dim} entries per grid (one per domain axis), got {grid}"
            )
            return where, []
    return where, [(dt, _shape(g, b.dim)) for g in grids for dt in dts]


def _plan_methods(b: _Builder, times, output) -> list[StudyRun]:
    doc = b.doc
    stability = doc.kind == "stability"
    steps = doc.steps or DEFAULT_STEPS
    planned = []
    seen: dict[str, dict] = {}
    for i, spec in enumerate(doc.method):
        if spec.label in seen and seen[spec.label] != spec.stepper:
            b.problems.append(
                f"'study.method[{i}].label': '{spec.label}' is used by another method with a different "
                f"stepper ({seen[spec.label]}); one label is one method"
            )
        seen.setdefault(spec.label, spec.stepper)
        t_end = spec.t_end if spec.t_end is not None else b.t_end
        if not stability and t_end > b.t_end:
            b.problems.append(f"'study.method[{i}].t_end': expected at most time.t_end = {b.t_end:g}, got {t_end:g}")
        if not stability and not any(t <= t_end + 1e-12 for t in times):
            b.problems.append(
                f"'study.method[{i}].t_end': expected at least the earliest error time {min(times):g} "
                f"(the run is compared at the times it reaches), got {t_end:g}"
            )
        if stability and spec.t_end is not None:
            b.problems.append(f"'study.method[{i}].t_end': a stability study runs study.steps steps; remove t_end")
        where, points = _method_points(b, i, spec)
        for dt, shape in points:
            label = f"{where} at dt = {dt:g}, grid {list(shape)}"
            substeps = b.substeps(f"study.method[{i}]", spec.substeps, spec.stepper, dt, shape)
            run_t_end, run_output = t_end, output
            if stability:
                run_t_end = steps * dt
                every = max(1, steps // 10) * dt  # energy is checked where f is recorded
                run_output = {"field_interval": every, "cell_interval": every}
            config = b.config(label, _method_stepper(spec, substeps, stability), dt, shape, run_t_end, run_output)
            if config is not None:
                planned.append(
                    StudyRun(
                        "map" if stability else "method",
                        spec.label,
                        dt,
                        shape,
                        run_t_end,
                        spec.budget or doc.budget,
                        config,
                        substeps,
                    )
                )
    return planned


def _work_precision_checks(b: _Builder, times, methods: list[StudyRun]) -> list[str]:
    ref = b.doc.reference
    problems = []
    if ref is None:
        return ["missing section [study.reference] (a work-precision study needs dt and grid of its reference)"]
    finest_dt = min((m.dt for m in methods), default=math.inf)
    ref_points = _grid_order(_shape(ref.grid, b.dim))
    # a reference at the finest method dt still measures space (and the coarser dts) if it is finer in space
    # than every method run at that dt: a space-resolved reference (the resolved-kernel studies)
    same_dt_same_grid = [m for m in methods if m.dt == ref.dt and _grid_order(m.shape) >= ref_points]
    if ref.dt > finest_dt or same_dt_same_grid:
        problems.append(
            f"'study.reference.dt': expected a dt finer than every method dt (finest: {finest_dt:g}), "
            f"or equal to it with a grid finer than every method grid at that dt, got {ref.dt:g}"
        )
    coarser = [m for m in methods if _grid_order(m.shape) > ref_points]
    if coarser:
        problems.append(
            f"'study.reference.grid': expected a grid at least as fine as every method grid, but "
            f"method '{coarser[0].method}' uses {list(coarser[0].shape)}"
        )
    for t in times:
        if t > b.t_end + 1e-12:
            problems.append(f"'study.times': expected times <= time.t_end = {b.t_end:g}, got {t:g}")
    return problems


def _output(file_output: dict | None, times) -> dict:
    """Snapshots at the error times at least: the file's [output], or every gcd(times)."""
    every = _interval(times)
    out = {"field_interval": every, "cell_interval": every}
    out.update(file_output or {})
    return out


def _time_problems(times, output: dict) -> list[str]:
    problems = []
    for key in ("field_interval", "cell_interval"):
        interval = output.get(key)
        if not isinstance(interval, (int, float)) or interval <= 0:
            continue
        for t in times:
            ratio = t / interval
            if abs(ratio - round(ratio)) > 1e-6 * max(ratio, 1):
                problems.append(
                    f"'output.{key}' = {interval:g}: every error time must be a snapshot, but study.times has {t:g}"
                )
    return problems


def study_from_section(document: dict, base: dict, header: dict, path, text: str = "") -> Study:
    """Validate the [study] section of an experiment document into a Study (every run built and validated).

    ``base`` is the run configuration every point starts from (the scene's
    defaults with the file's sections merged in); ConfigError otherwise.
    """
    path = Path(path)
    source = str(path)
    doc = _section(document, source)
    b = _Builder(doc, base, source, document.get("output"))
    kind = doc.kind
    times = tuple(sorted(doc.times or [b.t_end]))
    problems = []
    if kind == "work-precision":
        for key in ("map",):
            if getattr(doc, key) is not None:
                problems.append(f'section [study.{key}] belongs to a stability study (study.kind = "stability")')
        if doc.steps is not None:
            problems.append("'study.steps' belongs to a stability study; a work-precision study runs to time.t_end")
        output = _output(b.file_output, times)
        problems += _time_problems(times, output)
        methods = _plan_methods(b, times, output)
        problems += _work_precision_checks(b, times, methods)
        runs = []
        if doc.reference is not None and not problems:
            shapes = sorted({m.shape for m in methods}, key=_grid_order)
            runs = _plan_reference(b, times, output) + _plan_grid_references(
                b, [s for s in shapes if s != _shape(doc.reference.grid, b.dim)], output
            )
        runs += methods
    else:
        for key in ("reference",):
            if getattr(doc, key) is not None:
                problems.append(f"section [study.{key}] belongs to a work-precision study")
        if doc.times is not None:
            problems.append("'study.times' belongs to a work-precision study; a stability study runs study.steps")
        runs = _plan_methods(b, times, None)
    problems += b.problems
    if problems:
        raise ConfigError(problems, source)
    chart_times = tuple(doc.charts.times or sorted(times, reverse=True))
    bad = [t for t in chart_times if not any(abs(t - s) < 1e-9 for s in times)]
    if bad and kind == "work-precision":
        raise ConfigError(
            [f"'study.charts.times': expected times listed in study.times {list(times)}, got {bad}"], source
        )
    labels = tuple(dict.fromkeys(m.label for m in doc.method))
    return Study(
        path=path,
        text=text,
        kind=kind,
        name=header["name"],
        scene=header["scene"],
        description=header.get("description", ""),
        t_end=b.t_end,
        times=times,
        chart_times=chart_times,
        measures=tuple(doc.charts.measures),
        steps=doc.steps or DEFAULT_STEPS,
        runs=tuple(runs),
        methods=labels,
        vessel_threshold=doc.vessel_threshold,
        smoke=doc.smoke,
    )
