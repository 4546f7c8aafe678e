"""One ``plot_folder`` call as an object: the runs, the options, what has been written or skipped so far."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import xarray as xr

from ._common import SEED, save, save_table
from .collection import Collection

DEFAULT_METRICS = ("vessel_area", "vessel_length", "branch_points", "mean_x")


SMALL_SWEEP = 6  # sweeps of up to this many runs get the per-run figures of every run by default


FIGURES = "figures"


class NotApplicable(Exception):
    """This folder cannot give this figure (the reason is the message); the other kinds go on."""


@dataclass
class PlotJob:
    """One ``plot_folder`` call: the runs, the options, and what has been written or skipped so far."""

    collection: Collection
    out: Path
    folder: Path | None = None  # the results folder (its analysis/ tables: sensitivity, explore)
    rows: str | None = None
    cols: str | None = None
    metrics: tuple[str, ...] = DEFAULT_METRICS
    runs: tuple[str, ...] = ()
    times: tuple[float, ...] | None = None
    written: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    vegf_drawn: dict = field(default_factory=dict)  # VEGF profile -> the slug of the run it was drawn for

    @property
    def time(self) -> float | None:
        """The time of single-time figures: the last of ``times``."""
        return self.times[-1] if self.times else None

    @cached_property
    def metric_values(self) -> xr.Dataset:
        """The metrics of every completed run over the sweep dims (vessel metrics need 2-D runs)."""
        if not self.any_completed:
            raise NotApplicable("no completed run to measure")
        if not self.two_d:
            raise NotApplicable("the vessel metrics are 2-D only")
        return self.collection.metrics()

    @property
    def two_d(self) -> bool:
        return all(h.get("dim", 2) == 2 for h in self.collection.headers.values())

    @property
    def any_completed(self) -> bool:
        return bool((self.collection.points["status"] == "completed").any())

    def save(self, fig, name: str, table=None) -> None:
        """Save ``fig`` as ``name``.png, and ``table`` (a DataFrame or Dataset) as ``name``.csv beside it."""
        self.written.append(save(fig, self.out / f"{name}.png"))
        if table is not None:
            frame = table.to_dataframe() if isinstance(table, xr.Dataset) else table
            self.written.append(save_table(frame, self.out / f"{name}.csv"))

    def slug(self, run_id: str) -> str:
        """A file-name part naming a run: its sweep coordinates, or the experiment name for a lone run."""
        coords = self.collection.coords_of(run_id)
        if not coords:
            return _safe(self.collection.name or run_id)
        return _safe("_".join(f"{k}{_short(v)}" for k, v in coords.items()))

    def selected_runs(self) -> list[str]:
        """``runs``, "all", or by default every run of a small sweep (up to ``SMALL_SWEEP``), else the first
        completed run (the first run if none completed)."""
        ids = self.collection.run_ids()
        if "all" in self.runs or (not self.runs and len(ids) <= SMALL_SWEEP):
            return ids
        for rid in self.runs:
            if rid not in ids:
                listed = ", ".join(ids[:8]) + (f" and {len(ids) - 8} more" if len(ids) > 8 else "")
                raise ValueError(f"no run '{rid}' in the folder; runs: {listed}")
        if self.runs:
            return list(self.runs)
        done = [rid for rid in ids if self.collection.status(rid) == "completed"]
        return (done or ids)[:1]

    def non_seed_dims(self) -> list[str]:
        """The sweep dims but the seed, those over mu and M first (by their keys, whatever their names)."""
        ranked = [d for d in map(self.collection.key_dim, ("params.mu", "params.M")) if d is not None]
        return ranked + [d for d in self.collection.dims if d not in ranked and d != SEED]


def _short(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=-]+", "-", text).strip("-")
