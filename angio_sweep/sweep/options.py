"""How a sweep runs (``SweepOptions``) and what came of it (``SweepResult``: a ``RunOutcome`` per run)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .locks import STALE_AFTER, checked_stale_after


@dataclass(frozen=True)
class RunOutcome:
    """What happened to one run of the sweep."""

    run_id: str
    path: Path
    status: str  # completed, failed (the model failed: recorded in the file), error (nothing written)
    wall_time: float
    label: str = ""
    failure_reason: str = ""
    skipped: bool = False  # an existing result was kept
    by_other: bool = False  # another runner computed it meanwhile
    compute_time: float = math.nan  # step 0 to the end, without set-up and compilation (nan: not recorded)


@dataclass
class SweepOptions:
    """How to run: where to, on what, and what to do with existing results."""

    out_dir: Path | None = None
    mode: str = "auto"  # auto (serial unless local dask is sooner: backends.auto_mode), serial, local, scheduler
    workers: int | None = None
    scheduler: str | None = None
    # numba's threads for each run (the CG of 1000 x 1000 grids runs on them); default: all cores serially,
    # cores // workers on local dask. Two runners on one machine each using all cores slow down many times over
    threads: int | None = None
    retry_failed: bool = False
    overwrite: bool = False
    verify: bool = False  # read every result back whole first, as ``status --verify`` does (damage the index hides)
    stale_after: float = STALE_AFTER
    heartbeat: float | None = None
    poll: float = 0.5
    progress_every: float = 10.0  # plain progress lines (not a terminal): at most one per run this often
    stream: object = None
    quiet: bool = False
    live: bool | None = None  # live bars (default: when the stream is a terminal)
    dashboard: bool = True  # a local dask cluster's dashboard on a free port of 127.0.0.1
    lost_after: float = 60.0  # no dask worker this long: say so (and keep waiting)
    estimate: bool = True  # mode auto: estimate the cost (earlier results, else a timing run) to pick serial or dask

    def __post_init__(self):  # before anything is written: a bad timeout makes runners take each other's runs
        checked_stale_after(self.stale_after)


@dataclass
class SweepResult:
    folder: Path
    outcomes: list[RunOutcome] = field(default_factory=list)

    @property
    def failed(self) -> list[RunOutcome]:
        return [o for o in self.outcomes if o.status != "completed"]
