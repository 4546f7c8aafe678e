"""The schema of one run: the fully resolved configuration, as strict pydantic models.

A :class:`RunConfig` says everything a run needs: nothing is read from global
state. Experiment files (``experiment.py``) and the Python API both end here;
``simulate.run`` takes a RunConfig and returns a dataset. Models are strict:
unknown keys, wrong types (a string for a number, a float for an integer, a
bool anywhere a number is expected) and out-of-range values are errors that
name the key path.
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import Field, create_model, field_validator, model_validator

from ..model.params import PARAMS
from .base import StrictModel, located
from .steppers import EXPLICIT_SOLVERS, PointwiseStepper, PyPdeStepper, StepperConfig, explicit_dt_limit

# Seeds: numpy's SeedSequence takes any integer >= 0, but every result records its seed as a netCDF
# attribute, which is a signed 64-bit integer at most.
SEED_LIMIT = 2**63
SEED_RANGE_TEXT = "an integer with 0 <= seed < 2**63 = 9223372036854775808 (results store it as a 64-bit integer)"


# --- model parameters (Table 1) ---------------------------------------------------


def _check_param_range(cls, value: float, info):
    problem = PARAMS[info.field_name].check(value)
    if problem:
        raise ValueError(f"expected {problem}, got {value!r}")
    return value


# Any: mypy checks a **-unpacked dict's values against create_model's named keywords (__config__, ...) too.
_PARAM_FIELDS: dict[str, Any] = {
    name: (float, Field(p.default, description=p.description)) for name, p in PARAMS.items()
}
_ParamsModel = create_model(
    "ModelParams",
    __base__=StrictModel,
    __validators__={"range": field_validator(*PARAMS)(_check_param_range)},
    **_PARAM_FIELDS,
)

if TYPE_CHECKING:

    class ModelParams(StrictModel):
        """What a type checker sees of the model built above: one float field per name in PARAMS."""

        def __getattr__(self, name: str) -> float: ...

else:
    ModelParams = _ParamsModel


# --- VEGF profiles -----------------------------------------------------------------


class NoVegf(StrictModel):
    """c = 0."""

    kind: Literal["none"] = Field("none", description="the VEGF profile c: none (c = 0), linear or gaussian")


class LinearVegf(StrictModel):
    """c = offset + slope . x (slope is the constant gradient, one entry per axis)."""

    kind: Literal["linear"] = Field(
        "linear", description="the VEGF profile c: none, linear (c = offset + slope . x) or gaussian"
    )
    slope: list[float] = Field(description="the gradient of c, one entry per grid axis ([100.0, 0.0]: c = 100 x)")
    offset: float = Field(0.0, description="the value of c at the origin")


class GaussianVegf(StrictModel):
    """c = amplitude exp(-rate |x - centre|^2), a source such as a tumour."""

    kind: Literal["gaussian"] = Field(
        "gaussian", description="the VEGF profile c: none, linear or gaussian (c = amplitude exp(-rate |x - centre|^2))"
    )
    amplitude: float = Field(description="the peak value of c, at the centre")
    rate: float = Field(gt=0, description="the decay rate of c with the squared distance to the centre")
    centre: list[float] = Field(description="where c peaks, one entry per grid axis (the tumour scene: [50.0, 0.0])")


VegfConfig = Annotated[NoVegf | LinearVegf | GaussianVegf, Field(discriminator="kind")]
VEGF_KINDS = ("none", "linear", "gaussian")


# --- cells -------------------------------------------------------------------------


class CellsConfig(StrictModel):
    """Initial cells: a seeded normal draw, or explicit positions and polarities."""

    count: int = Field(ge=1, description="number of cells")
    position_mean: list[float] = Field(description="mean of the normal draw of the initial positions, per axis")
    position_std: list[float] = Field(description="standard deviation of that draw, per axis (>= 0)")
    polarity_mean: list[float] = Field(description="mean of the normal draw of the initial polarities q, per axis")
    polarity_std: list[float] = Field(description="standard deviation of that draw, per axis (>= 0)")
    x_floor: float | None = Field(
        None, description="paper rule: an initial x below the domain's lower x edge is set to this value"
    )
    positions: list[list[float]] | None = Field(None, description="explicit initial positions, a row per cell")
    polarities: list[list[float]] | None = Field(None, description="explicit polarities, a non-zero row per cell")
    boundary: Literal["reflect", "clamp", "none"] = Field("reflect", description="at a wall: reflect, clamp, nothing")

    @field_validator("position_std", "polarity_std")
    @classmethod
    def _non_negative(cls, value: list[float]):
        if any(v < 0 or not math.isfinite(v) for v in value):
            raise ValueError(f"expected standard deviations >= 0, got {value}")
        return value

    @model_validator(mode="after")
    def _explicit_consistent(self):
        for key in ("positions", "polarities"):
            rows = getattr(self, key)
            if rows is not None and len(rows) != self.count:
                raise ValueError(f"{key} has {len(rows)} rows but count = {self.count}")
        if self.polarities is not None:
            if any(math.hypot(*row) == 0 for row in self.polarities):
                raise ValueError("polarities must be non-zero vectors (qhat = q/|q|)")
        return self


# --- numerics ----------------------------------------------------------------------


class GridConfig(StrictModel):
    """Cell-centred Cartesian grid: ``shape`` points on ``domain`` = [[lo, hi], ...]."""

    domain: list[list[float]] = Field(min_length=1, max_length=3, description="[[lo, hi]] per axis (one to three)")
    shape: list[int] = Field(min_length=1, max_length=3, description="grid points per axis, one per domain axis")

    @model_validator(mode="after")
    def _consistent(self):
        problems = []
        if len(self.domain) != len(self.shape):
            problems.append(
                (
                    "shape",
                    f"expected one entry per domain axis ({len(self.domain)}), got {len(self.shape)}: {self.shape}",
                )
            )
        for i, axis in enumerate(self.domain):
            if len(axis) != 2 or not axis[0] < axis[1] or not all(map(math.isfinite, axis)):
                problems.append((f"domain[{i}]", f"expected [lo, hi] with finite lo < hi, got {axis}"))
        for i, n in enumerate(self.shape):
            if n < 4:
                problems.append((f"shape[{i}]", f"expected an integer >= 4, got {n}"))
        if problems:
            raise located(problems)
        return self

    @property
    def dim(self) -> int:
        return len(self.shape)

    @property
    def spacing(self) -> list[float]:
        return [(hi - lo) / n for (lo, hi), n in zip(self.domain, self.shape)]


class TimeConfig(StrictModel):
    t_end: float = Field(gt=0, allow_inf_nan=False, description="when the run ends (a whole number of steps)")
    dt: float = Field(0.002, gt=0, allow_inf_nan=False, description="the time step (the field's too, unless substeps)")

    @property
    def steps(self) -> int:
        return int(round(self.t_end / self.dt))

    @model_validator(mode="after")
    def _whole_steps(self):
        steps = self.t_end / self.dt
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise located(
                [("t_end", f"expected a whole number of steps of time.dt = {self.dt}, got t_end / dt = {steps:.6g}")]
            )
        return self


class NoiseConfig(StrictModel):
    """``paper``: eq 3.5 per step. ``ou``: Ornstein-Uhlenbeck with theta = alpha/dt_ref
    (equal to the paper's rule at dt = dt_ref), driven by one Brownian path sampled
    on a lattice of ``dt_path`` so that every dt that divides into it sees the same path."""

    kind: Literal["paper", "ou"] = Field("paper", description="paper: eq 3.5 each step; ou: the OU process of it")
    dt_ref: float = Field(0.002, gt=0, description="ou: the dt at which the OU process equals the paper's rule")
    dt_path: float = Field(0.0005, gt=0, description="ou: the lattice on which the one Brownian path is sampled")


OutputField = Literal["f", "H"]
DEFAULT_OUTPUT_FIELDS: tuple[OutputField, ...] = ("f",)


class OutputConfig(StrictModel):
    field_interval: float = Field(
        1.0, gt=0, allow_inf_nan=False, description="time between f snapshots, a multiple of dt"
    )
    cell_interval: float = Field(
        0.1, gt=0, allow_inf_nan=False, description="time between cell snapshots, a multiple of dt"
    )
    fields: list[OutputField] = Field(
        default_factory=lambda: list(DEFAULT_OUTPUT_FIELDS),
        min_length=1,
        description="the fields saved: f, and H (the cells' kernel field) if asked",
    )


class ReductionsConfig(StrictModel):
    """Work the simulator skips because it costs less accuracy than stated; each can be turned off.

    - ``ode_exact``: M = 0 uses the exact update f exp(-mu H dt), no fourth-order solve
      (off: the semi-implicit step with M = 0, which is backward Euler: local error
      <= (dt mu H)^2 / 2 per step).
    - ``h_cutoff``: H summed only within a5 ln(N / h_tol) of each cell, so |H - H_full| <= h_tol.
    - ``field_region``: f updated only where H > 0 (elsewhere the full update is at most
      dt h_tol |rate| per step).
    - ``vanishing_terms``: no noise draws when the noise amplitude is 0, no VEGF work when c = 0.
    """

    ode_exact: bool = Field(True, description="M = 0: the exact pointwise update f exp(-mu H dt), no solve")
    h_cutoff: bool = Field(True, description="H summed only within a5 ln(N / h_tol) of each cell")
    field_region: bool = Field(True, description="f updated only where H > 0")
    vanishing_terms: bool = Field(True, description="no noise draws when the noise is 0, no VEGF work when c = 0")


class ChecksConfig(StrictModel):
    """Blow-up detection, applied every ``check_every`` steps."""

    f_lower: float = Field(-0.5, description="fail when f falls below this")
    f_upper: float = Field(1.5, description="fail when f rises above this")
    check_every: int = Field(1, ge=1, description="steps between blow-up checks")
    energy_growth: float = Field(1e6, gt=1, description="fail when E exceeds this factor times max(|E0|, 1)")
    q_max: float | None = Field(
        None,
        gt=0,
        allow_inf_nan=True,
        description="fail when a cell's |q| exceeds this; unset: 1000 times the largest |q| the model "
        "allows with these parameters (coupling.polarity_scale); inf: never",
    )


class RunConfig(StrictModel):
    """Everything one run needs. ``model_dump(mode='json')`` is its identity."""

    name: str = Field(min_length=1, description="the run's name (an experiment file's experiment.name)")
    scene: str = Field(description="the built-in scene the run starts from (angio-sweep scenes)")
    seed: int = Field(0, description="0 <= seed < 2**63")
    params: ModelParams = Field(default_factory=ModelParams)
    vegf: VegfConfig
    cells: CellsConfig
    grid: GridConfig
    time: TimeConfig
    stepper: StepperConfig
    noise: NoiseConfig = Field(default_factory=NoiseConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)
    checks: ChecksConfig = Field(default_factory=ChecksConfig)
    reductions: ReductionsConfig = Field(default_factory=ReductionsConfig)

    @field_validator("seed")
    @classmethod
    def _seed_range(cls, value: int):
        if not 0 <= value < SEED_LIMIT:
            raise ValueError(f"expected {SEED_RANGE_TEXT}, got {value!r}")
        return value

    @model_validator(mode="before")
    @classmethod
    def _resolve_auto_stepper(cls, data: Any):
        """``stepper.name = "auto"``: pointwise-exact for M = 0 (unless reductions.ode_exact
        is off), semi-implicit otherwise.

        Runs before field validation, so ``params`` may be anything here: a
        non-table ``params`` resolves with the default M and is then reported by
        the field validation ("expected a table").
        """
        if isinstance(data, dict) and isinstance(data.get("stepper"), dict):
            stepper = dict(data["stepper"])
            if stepper.get("name", "auto") == "auto":
                params = data.get("params")
                m = params.get("M", PARAMS["M"].default) if isinstance(params, dict) else PARAMS["M"].default
                reductions = data.get("reductions")
                exact = reductions.get("ode_exact", True) if isinstance(reductions, dict) else True
                stepper["name"] = "pointwise-exact" if m == 0 and exact is True else "semi-implicit"
                if stepper["name"] == "pointwise-exact":
                    stepper = {k: v for k, v in stepper.items() if k in ("name", "h_tol", "space_order")}
                data = {**data, "stepper": stepper}
        return data

    @model_validator(mode="after")
    def _consistent(self):
        problems = self._dimension_problems() + self._interval_problems() + self._stability_problems()
        if isinstance(self.stepper, PointwiseStepper) and self.params.M != 0:
            problems.append(
                (
                    "stepper.name",
                    f"expected a stepper that solves M != 0 (semi-implicit, pypde), "
                    f"got 'pointwise-exact', which solves only M = 0, "
                    f"but params.M = {self.params.M}",
                )
            )
        if problems:
            raise located(problems)
        return self

    def _dimension_problems(self) -> list[tuple[str, str]]:
        """Every vector has one entry per grid axis; explicit positions lie in the domain."""
        d = self.grid.dim
        problems = []
        vectors = {
            "cells.position_mean": self.cells.position_mean,
            "cells.position_std": self.cells.position_std,
            "cells.polarity_mean": self.cells.polarity_mean,
            "cells.polarity_std": self.cells.polarity_std,
        }
        if isinstance(self.vegf, LinearVegf):
            vectors["vegf.slope"] = self.vegf.slope
        if isinstance(self.vegf, GaussianVegf):
            vectors["vegf.centre"] = self.vegf.centre
        for key, vec in vectors.items():
            if len(vec) != d:
                problems.append((key, f"expected {d} entries (one per grid axis), got {len(vec)}: {vec}"))
        for key in ("positions", "polarities"):
            rows = getattr(self.cells, key)
            for i, row in enumerate(rows or []):
                if len(row) != d:
                    problems.append((f"cells.{key}[{i}]", f"expected {d} entries (one per grid axis), got {row}"))
        for i, row in enumerate(self.cells.positions or []):
            for a, (v, (lo, hi)) in enumerate(zip(row, self.grid.domain)):
                if not lo <= v <= hi:
                    problems.append(
                        (f"cells.positions[{i}][{a}]", f"expected a value in the domain [{lo}, {hi}], got {v}")
                    )
        return problems

    def _interval_problems(self) -> list[tuple[str, str]]:
        """Output intervals are whole multiples of dt (snapshots are taken at steps, never between)."""
        problems = []
        dt = self.time.dt
        for key in ("field_interval", "cell_interval"):
            interval = getattr(self.output, key)
            ratio = interval / dt
            if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
                problems.append((f"output.{key}", f"expected a whole multiple of time.dt = {dt}, got {interval}"))
        return problems

    def _stability_problems(self) -> list[tuple[str, str]]:
        """An explicit py-pde solver at a field dt past its stability limit would blow up: say so now."""
        stepper = self.stepper
        if (
            not isinstance(stepper, PyPdeStepper)
            or stepper.solver not in EXPLICIT_SOLVERS
            or stepper.adaptive
            or stepper.allow_unstable
        ):
            return []
        dt_max = explicit_dt_limit(
            stepper.solver, self.grid.spacing, self.params.D, self.params.M, self.params.mu, stepper.space_order
        )
        field_dt = self.time.dt / stepper.substeps
        if field_dt <= dt_max:
            return []
        needed = math.ceil(self.time.dt / dt_max * (1 + 1e-12))
        grid = " x ".join(map(str, self.grid.shape))
        return [
            (
                "stepper.substeps",
                (
                    f"expected a field dt = time.dt / substeps within the stability limit of explicit "
                    f"'{stepper.solver}' on the {grid} grid (dx = {', '.join(f'{h:.4g}' for h in self.grid.spacing)}; "
                    f"largest stable field dt at H = 1: {dt_max:.3g}), got {self.time.dt} / {stepper.substeps} = "
                    f"{field_dt:.3g}; use substeps >= {needed}, a smaller time.dt, a coarser grid, or set "
                    f"stepper.allow_unstable = true"
                ),
            )
        ]

    @property
    def dim(self) -> int:
        return self.grid.dim

    def to_json(self) -> str:
        return json.dumps(self.model_dump(mode="json"), sort_keys=True)


# the sections of a run's configuration (its tables in an experiment file): every RunConfig field
# that is a model of its own, in declaration order
CONFIG_SECTIONS = tuple(name for name in RunConfig.model_fields if name not in ("name", "scene", "seed"))
