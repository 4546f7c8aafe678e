"""The fully resolved configuration of one run, and its validation.

A :class:`RunConfig` says everything a run needs: nothing is read from global
state. Experiment files (``experiment.py``) and the Python API both end here;
``simulate.run`` takes a RunConfig and returns a dataset. Models are strict:
unknown keys, wrong types (a string for a number, a float for an integer, a
bool anywhere a number is expected) and out-of-range values are errors that
name the key path.
"""

from __future__ import annotations

import difflib
import json
import math
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model, field_validator, model_validator

from .params import PARAMS


class ConfigError(ValueError):
    """Invalid configuration. ``str(err)`` names the source, key path and expectation."""

    def __init__(self, problems: list[str], source: str | None = None):
        self.problems = problems
        self.source = source
        head = f"{source}: " if source else ""
        if len(problems) == 1:
            super().__init__(head + problems[0])
        else:
            super().__init__(head + f"{len(problems)} problems:\n" + "\n".join(f"  - {p}" for p in problems))


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, validate_default=True)


# --- model parameters (Table 1) ---------------------------------------------------


def _check_param_range(cls, value: float, info):
    problem = PARAMS[info.field_name].check(value)
    if problem:
        raise ValueError(f"expected {problem}, got {value!r}")
    return value


ModelParams = create_model(
    "ModelParams",
    __base__=_Strict,
    __validators__={"range": field_validator(*PARAMS)(_check_param_range)},
    **{name: (float, Field(p.default, description=p.description)) for name, p in PARAMS.items()},
)


# --- VEGF profiles -----------------------------------------------------------------


class NoVegf(_Strict):
    """c = 0."""

    kind: Literal["none"] = "none"


class LinearVegf(_Strict):
    """c = offset + slope . x (slope is the constant gradient, one entry per axis)."""

    kind: Literal["linear"] = "linear"
    slope: list[float]
    offset: float = 0.0


class GaussianVegf(_Strict):
    """c = amplitude exp(-rate |x - centre|^2), a source such as a tumour."""

    kind: Literal["gaussian"] = "gaussian"
    amplitude: float
    rate: float = Field(gt=0)
    centre: list[float]


VegfConfig = Annotated[Union[NoVegf, LinearVegf, GaussianVegf], Field(discriminator="kind")]
VEGF_KINDS = ("none", "linear", "gaussian")


# --- cells -------------------------------------------------------------------------


class CellsConfig(_Strict):
    """Initial cells: a seeded normal draw, or explicit positions and polarities."""

    count: int = Field(ge=1)
    position_mean: list[float]
    position_std: list[float]
    polarity_mean: list[float]
    polarity_std: list[float]
    x_floor: float | None = Field(
        None, description="paper rule: an initial x below the domain's lower x edge is set to this value"
    )
    positions: list[list[float]] | None = None
    polarities: list[list[float]] | None = None
    boundary: Literal["reflect", "clamp", "none"] = "reflect"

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


class GridConfig(_Strict):
    """Cell-centred Cartesian grid: ``shape`` points on ``domain`` = [[lo, hi], ...]."""

    domain: list[list[float]] = Field(min_length=1, max_length=3)
    shape: list[int] = Field(min_length=1, max_length=3)

    @model_validator(mode="after")
    def _consistent(self):
        if len(self.domain) != len(self.shape):
            raise ValueError(f"domain has {len(self.domain)} axes but shape has {len(self.shape)}")
        for i, axis in enumerate(self.domain):
            if len(axis) != 2 or not axis[0] < axis[1]:
                raise ValueError(f"domain[{i}] must be [lo, hi] with lo < hi, got {axis}")
        for i, n in enumerate(self.shape):
            if n < 4:
                raise ValueError(f"shape[{i}] must be an integer >= 4, got {n}")
        return self

    @property
    def dim(self) -> int:
        return len(self.shape)

    @property
    def spacing(self) -> list[float]:
        return [(hi - lo) / n for (lo, hi), n in zip(self.domain, self.shape)]


class TimeConfig(_Strict):
    t_end: float = Field(gt=0, allow_inf_nan=False)
    dt: float = Field(0.002, gt=0, allow_inf_nan=False)

    @property
    def steps(self) -> int:
        return int(round(self.t_end / self.dt))

    @model_validator(mode="after")
    def _whole_steps(self):
        steps = self.t_end / self.dt
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ValueError(f"t_end / dt must be a whole number of steps, got {steps:.6g}")
        return self


class SemiImplicitStepper(_Strict):
    """Eq. 3.4: fourth-order term and -mu f implicit, w'(f) explicit, times H^{n+1}.

    Solved on the points where H > h_tol (f is unchanged elsewhere, which
    differs from the full update by at most dt * h_tol * |rate| per step): by
    preconditioned CG where H is large, by explicit Euler where H is below
    ``explicit_safety`` times the explicit stability limit.
    """

    name: Literal["semi-implicit"] = "semi-implicit"
    h_tol: float = Field(1e-12, gt=0, lt=1)
    cg_rtol: float = Field(1e-10, gt=0, lt=1)
    cg_maxiter: int = Field(2000, ge=1)
    explicit_safety: float = Field(
        0.5, ge=0, lt=1, description="explicit Euler where H < this times its stability limit; 0: implicit everywhere"
    )


class PointwiseStepper(_Strict):
    """M = 0 only: the exact update f <- f exp(-mu H dt)."""

    name: Literal["pointwise-exact"] = "pointwise-exact"
    h_tol: float = Field(1e-12, gt=0, lt=1)


PYPDE_SOLVERS = ("euler", "runge-kutta", "implicit", "crank-nicolson", "adams-bashforth", "scipy")


class PyPdeStepper(_Strict):
    """One of py-pde's stock solvers on the same PDE class, for comparison."""

    name: Literal["pypde"] = "pypde"
    solver: Literal["euler", "runge-kutta", "implicit", "crank-nicolson", "adams-bashforth", "scipy"] = "euler"
    substeps: int = Field(1, ge=1, description="field steps per cell step (field dt = dt / substeps)")
    adaptive: bool = False
    backend: Literal["numba", "numpy"] = "numba"


StepperConfig = Annotated[Union[SemiImplicitStepper, PointwiseStepper, PyPdeStepper], Field(discriminator="name")]
STEPPER_NAMES = ("auto", "semi-implicit", "pointwise-exact", "pypde")


class NoiseConfig(_Strict):
    """``paper``: eq 3.5 per step. ``ou``: Ornstein-Uhlenbeck with theta = alpha/dt_ref
    (equal to the paper's rule at dt = dt_ref), driven by one Brownian path sampled
    on a lattice of ``dt_path`` so that every dt that divides into it sees the same path."""

    kind: Literal["paper", "ou"] = "paper"
    dt_ref: float = Field(0.002, gt=0)
    dt_path: float = Field(0.0005, gt=0)


class OutputConfig(_Strict):
    field_interval: float = Field(1.0, gt=0, allow_inf_nan=False)
    cell_interval: float = Field(0.1, gt=0, allow_inf_nan=False)
    fields: list[Literal["f", "H"]] = Field(default_factory=lambda: ["f"], min_length=1)


class ChecksConfig(_Strict):
    """Blow-up detection, applied every ``check_every`` steps."""

    f_lower: float = -0.5
    f_upper: float = 1.5
    check_every: int = Field(1, ge=1)
    energy_growth: float = Field(1e6, gt=1, description="fail when E exceeds this factor times max(|E0|, 1)")


class RunConfig(_Strict):
    """Everything one run needs. ``model_dump(mode='json')`` is its identity."""

    name: str = Field(min_length=1)
    scene: str
    seed: int = Field(0, ge=0)
    params: ModelParams = Field(default_factory=ModelParams)  # type: ignore[valid-type]
    vegf: VegfConfig
    cells: CellsConfig
    grid: GridConfig
    time: TimeConfig
    stepper: StepperConfig
    noise: NoiseConfig = Field(default_factory=NoiseConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)
    checks: ChecksConfig = Field(default_factory=ChecksConfig)

    @model_validator(mode="before")
    @classmethod
    def _resolve_auto_stepper(cls, data: Any):
        if isinstance(data, dict) and isinstance(data.get("stepper"), dict):
            stepper = dict(data["stepper"])
            if stepper.get("name", "auto") == "auto":
                m = (data.get("params") or {}).get("M", PARAMS["M"].default)
                stepper["name"] = "pointwise-exact" if m == 0 else "semi-implicit"
                if stepper["name"] == "pointwise-exact":
                    stepper = {k: v for k, v in stepper.items() if k in ("name", "h_tol")}
                data = {**data, "stepper": stepper}
        return data

    @model_validator(mode="after")
    def _dimensions_agree(self):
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
                problems.append(f"{key} has {len(vec)} entries but the grid has {d} axes")
        for key in ("positions", "polarities"):
            rows = getattr(self.cells, key)
            if rows is not None and any(len(r) != d for r in rows):
                problems.append(f"cells.{key}: every row needs {d} entries (one per axis)")
        if self.cells.positions is not None:
            for i, row in enumerate(self.cells.positions):
                for a, (v, (lo, hi)) in enumerate(zip(row, self.grid.domain)):
                    if not lo <= v <= hi:
                        problems.append(f"cells.positions[{i}][{a}] = {v} lies outside the domain [{lo}, {hi}]")
        if isinstance(self.stepper, PointwiseStepper) and self.params.M != 0:
            problems.append(f"stepper.name: 'pointwise-exact' solves only M = 0, but params.M = {self.params.M}")
        if problems:
            raise ValueError("; ".join(problems))
        return self

    @property
    def dim(self) -> int:
        return self.grid.dim

    def to_json(self) -> str:
        return json.dumps(self.model_dump(mode="json"), sort_keys=True)


# --- error formatting --------------------------------------------------------------


def _allowed_keys(model: type[BaseModel], loc: tuple) -> list[str]:
    """Field names of the sub-model that ``loc`` (ending in the bad key) points into."""
    current: Any = model
    for part in loc[:-1]:
        fields = getattr(current, "model_fields", None)
        if fields is None or part not in fields:
            # discriminated unions put the tag in loc: match it to a member class
            members = [m for m in _union_members(current) if _tag(m) == part]
            if not members:
                return []
            current = members[0]
            continue
        current = _unwrap(fields[part].annotation)
    return list(getattr(current, "model_fields", {}))


def _unwrap(annotation):
    args = getattr(annotation, "__args__", None)
    if args:
        models = [a for a in args if isinstance(a, type) and issubclass(a, BaseModel)]
        if len(models) == 1:
            return models[0]
        return annotation
    return annotation


def _union_members(annotation) -> list:
    args = getattr(annotation, "__args__", ()) or ()
    out = []
    for a in args:
        if isinstance(a, type) and issubclass(a, BaseModel):
            out.append(a)
        else:
            out.extend(_union_members(a))
    return out


def _tag(model) -> str | None:
    for key in ("kind", "name"):
        field = model.model_fields.get(key)
        if field is not None:
            return field.default
    return None


def format_validation_error(err: ValidationError, model: type[BaseModel] = RunConfig) -> list[str]:
    """One readable line per problem: key path, what was expected, and a suggestion."""
    problems = []
    for e in err.errors():
        loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        path = ".".join(str(p) if not isinstance(p, int) else f"[{p}]" for p in loc).replace(".[", "[")
        if e["type"] == "extra_forbidden":
            allowed = _allowed_keys(model, loc)
            hint = difflib.get_close_matches(str(loc[-1]), allowed, n=1, cutoff=0.6)
            msg = f"unknown key '{path}'"
            msg += f" (did you mean '{hint[0]}'?)" if hint else ""
            if allowed:
                msg += f"; allowed keys here: {', '.join(sorted(allowed))}"
            problems.append(msg)
            continue
        got = e.get("input")
        got_text = "" if isinstance(got, dict) else f", got {got!r}"
        message = e["msg"].removeprefix("Value error, ")
        if e["type"] in ("float_type", "int_type", "bool_type", "string_type", "list_type"):
            message = message.replace("Input should be", "expected")
        if e["type"] == "missing":
            problems.append(f"'{path}' is required but missing")
        elif e["type"] == "union_tag_invalid":
            problems.append(f"'{path}': {message}")
        else:
            problems.append(f"'{path}': {message}{got_text}" if path else f"{message}{got_text}")
    return problems


def validate_run_config(data: dict, source: str | None = None) -> RunConfig:
    """Build a RunConfig from plain data, raising ConfigError with readable problems."""
    try:
        return RunConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_validation_error(err), source) from None
