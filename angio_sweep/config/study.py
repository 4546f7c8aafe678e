"""The schema of the ``[study]`` section of an experiment file (what ``sweep.study`` expands into runs).

Strict models like the run's own (``config.schema``): unknown keys, wrong types
and out-of-range values are errors naming ``study.method[2].dt`` and so on.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from .base import StrictModel


def _check_grids(value: list) -> list:
    """Each grid is an integer n >= 4 (n per axis) or a list of such integers."""
    for i, entry in enumerate(value):
        items = entry if isinstance(entry, list) else [entry]
        if not items or not all(type(n) is int and n >= 4 for n in items):
            raise ValueError(f"expected grids as integers >= 4 or lists of them ([nx, ny]), got entry {i}: {entry!r}")
    return value


def _check_positive(value: list[float]) -> list[float]:
    if any(not (math.isfinite(v) and v > 0) for v in value):
        raise ValueError(f"expected finite values > 0, got {value}")
    return value


class StudyHeader(StrictModel):
    """The [study] table's own keys (its sub-tables are StudySection's)."""

    kind: Literal["work-precision", "stability"] = Field(
        description="work-precision: methods x dt x grid against a fine reference; stability: which (dt, grid) "
        "points blow up"
    )
    times: list[float] | None = Field(
        None, min_length=1, description="work-precision: the error times (default: [time.t_end])"
    )
    steps: int | None = Field(None, ge=1, description="stability: steps per run (default 200)")
    budget: float = Field(
        1800.0, gt=0, description="seconds of compute per run; past it the run is recorded as failed (budget)"
    )
    vessel_threshold: float = Field(
        0.5, gt=0, lt=1, description="the vessel is where f is below this (the vessel-area error measure)"
    )
    smoke: bool = Field(
        False,
        description="a smoke study: it checks the pipeline on small grids and short times, its numbers are not for "
        "conclusions (suggest marks an answer built from it)",
    )

    @field_validator("times")
    @classmethod
    def _times(cls, value):
        return None if value is None else _check_positive(value)


class ReferenceSpec(StrictModel):
    """The [reference] table: the finest run, and how it is shown to be converged."""

    stepper: dict[str, Any] = Field(
        default_factory=lambda: {"name": "auto"},
        description="the reference's stepper, a [stepper] table (default: the scene's automatic stepper)",
    )
    dt: float = Field(gt=0, description="the reference's time step (finer than every method's)")
    grid: Any = Field(description="the reference's grid: n (n x n on the scene's domain) or [nx, ny]")
    check_dt: float | None = Field(
        None, gt=0, description="the dt of the reference's time check, one level coarser in time (default: 2 dt)"
    )
    check_grid: Any = Field(
        None, description="the grid of the reference's space check, one level coarser in space (default: grid / 2)"
    )
    check_each_grid: bool = Field(
        True,
        description="also run check_dt on every method grid (each grid's own reference measures the time error alone)",
    )
    check_time: bool = Field(
        True, description="run the reference's dt check (false: its time error is measured elsewhere)"
    )
    budget: float | None = Field(None, gt=0, description="seconds the reference runs may take (default: study.budget)")

    @model_validator(mode="after")
    def _time_check(self):
        if not self.check_time and self.check_dt is not None:
            raise ValueError("check_dt is given but check_time = false: expected one or the other")
        return self

    @field_validator("grid", "check_grid")
    @classmethod
    def _grid(cls, value):
        return value if value is None else _check_grids([value])[0]


class MethodSpec(StrictModel):
    """One [[method]] entry: a stepper and the dt x grid points it is run at."""

    label: str = Field(min_length=1, description="the method's name in the tables and charts")
    stepper: dict[str, Any] = Field(description="the method's stepper, a [stepper] table")
    dt: list[float] | None = Field(
        None, min_length=1, description="the time steps it runs at (default for a stability map: study.map.dt)"
    )
    grid: list[Any] | None = Field(
        None, min_length=1, description="the grids it runs on, each n or [nx, ny] (default: study.map.grid)"
    )
    substeps: Any = Field(
        None, description='pypde: field steps per time step, an integer or "stable" (the fewest within the limit)'
    )
    t_end: float | None = Field(None, gt=0, description="its runs' end time (default: time.t_end)")
    budget: float | None = Field(None, gt=0, description="seconds each of its runs may take (default: study.budget)")

    @field_validator("dt")
    @classmethod
    def _dts(cls, value):
        return None if value is None else _check_positive(value)

    @field_validator("grid")
    @classmethod
    def _grids(cls, value):
        return None if value is None else _check_grids(value)

    @field_validator("substeps")
    @classmethod
    def _substeps(cls, value):
        if value is None or value == "stable" or (type(value) is int and value >= 1):
            return value
        raise ValueError(f'expected an integer >= 1 or "stable", got {value!r}')


class MapSpec(StrictModel):
    """The [map] table of a stability study: the default dt and grid lists."""

    dt: list[float] = Field(min_length=1, description="the time steps of the map (its columns)")
    grid: list[Any] = Field(min_length=1, description="the grids of the map (its rows), each n or [nx, ny]")

    @field_validator("dt")
    @classmethod
    def _dts(cls, value):
        return _check_positive(value)

    @field_validator("grid")
    @classmethod
    def _grids(cls, value):
        return _check_grids(value)


ChartMeasure = Literal["field_l2", "field_max", "field_l2_degraded", "cells_rms", "vessel_area"]
DEFAULT_CHART_MEASURES: tuple[ChartMeasure, ...] = ("field_l2", "cells_rms")


class ChartSpec(StrictModel):
    """The [charts] table."""

    times: list[float] | None = Field(
        None, min_length=1, description="the times charted, each one of study.times (default: every one)"
    )
    measures: list[ChartMeasure] = Field(
        default_factory=lambda: list(DEFAULT_CHART_MEASURES), min_length=1, description="the error measures charted"
    )


class StudySection(StudyHeader):
    """The whole [study] section: its keys, [study.reference], [[study.method]], [study.map], [study.charts]."""

    reference: ReferenceSpec | None = None
    method: list[MethodSpec] = Field(min_length=1)
    map: MapSpec | None = None
    charts: ChartSpec = Field(default_factory=ChartSpec)


class StudyDocument(StrictModel):
    """Validates [study] at its place, so that errors name ``study.method[2].dt`` and not ``method[2].dt``."""

    study: StudySection
