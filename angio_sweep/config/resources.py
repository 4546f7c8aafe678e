"""How much memory a run needs, and whether that much is available: checked before anything runs.

A run holds its grid in memory for its whole life: the state ``[f, H]``, the
solver's work arrays and the support/neighbour index arrays of the cells (all
allocated per grid point), plus every field snapshot it keeps until the end
(``Recorder`` preallocates one float64 array per saved field per snapshot).
Measured with tracemalloc (peak of ``simulate.run`` and writing the result, tumour
scene, version 0.x, 128^2 and 256^2, fitted ``a * points + b``):

- semi-implicit / pointwise-exact: 258 bytes per grid point with 2 snapshots of f;
- py-pde explicit Euler: 348 bytes per grid point with 2 snapshots of f;
- each further snapshot: 8 bytes per grid point per saved field (f, H) in the recorder, and as much again
  while the dataset is built (fields are stored (y, x): the transposed copy); measured again after that
  change at 128^2 and 256^2 (21 snapshots, f or f and H): 186 + 15.7 per snapshot and field per point.

The estimate is ``PROCESS_BYTES + points * (BYTES_PER_POINT + 16 * snapshots * fields)`` plus the
cell snapshots, with BYTES_PER_POINT = 360 (above both measurements) and the
process's own footprint (Python, numba, py-pde: 0.34 GB resident measured).
It is an estimate of one run; a local dask sweep runs one per worker.

The machine's memory is its physical memory, or a smaller cgroup limit (a
container, a batch job). ``ANGIO_SWEEP_MEMORY_GIB`` overrides it: for a sweep
that runs on a cluster whose workers have more memory than the machine that
validates it.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from .errors import ConfigError

BYTES_PER_POINT = 360
BYTES_PER_SNAPSHOT_POINT = 16  # a float64 per saved field per snapshot, twice: the recorder and the dataset
PROCESS_BYTES = 350 * 2**20
MEMORY_ENV = "ANGIO_SWEEP_MEMORY_GIB"
GIB = 2**30


def field_snapshots(config) -> int:
    """Field snapshots a run keeps: every ``output.field_interval`` from t = 0, and the end time."""
    steps = config.time.steps
    every = max(1, int(round(config.output.field_interval / config.time.dt)))
    return steps // every + 1 + (1 if steps % every else 0)


def run_bytes(config) -> int:
    """Estimated peak memory of one run of ``config``, in bytes."""
    points = math.prod(config.grid.shape)
    snapshots = field_snapshots(config)
    per_point = BYTES_PER_POINT + BYTES_PER_SNAPSHOT_POINT * snapshots * len(config.output.fields)
    cell_every = max(1, int(round(config.output.cell_interval / config.time.dt)))
    cell_snapshots = config.time.steps // cell_every + 2
    cells = cell_snapshots * config.cells.count * config.dim * 8 * 3  # x, q, v
    return PROCESS_BYTES + points * per_point + cells


def _cgroup_limit() -> int | None:
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(path).read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            return int(text)
    return None


def machine_bytes() -> tuple[int | None, str]:
    """(memory available to a run in bytes, or None when unknown; where that figure comes from)."""
    override = os.environ.get(MEMORY_ENV)
    if override:
        try:
            value = float(override)
        except ValueError:
            value = -1.0
        if not value > 0 or not math.isfinite(value):
            raise ConfigError([f"{MEMORY_ENV}: expected a number of GiB > 0, got {override!r}"])
        return int(value * GIB), f"{MEMORY_ENV} = {override}"
    try:
        physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        physical = None
    limit = _cgroup_limit()
    if limit is not None and (physical is None or limit < physical):
        return limit, "the memory limit of the control group"
    return physical, "the physical memory"


def gib(n: int) -> str:
    return f"{n / GIB:.3g} GiB" if n < 1024 * GIB else f"{n / 1024 / GIB:.3g} TiB"


def run_class(config) -> str:
    """What the estimate depends on, as a label: ``256 x 256 grid, 31 snapshots of f``."""
    grid = " x ".join(map(str, config.grid.shape))
    return f"{grid} grid, {field_snapshots(config)} snapshots of {', '.join(config.output.fields)}"


def memory_lines(runs) -> list[str]:
    """One line per distinct estimate among ``runs`` (configs), for ``angio-sweep validate``."""
    total, where = machine_bytes()
    have = f"{gib(total)} of memory is available ({where})" if total else "the memory available is unknown"
    classes: dict[str, int] = {}
    for config in runs:
        classes.setdefault(run_class(config), run_bytes(config))
    return [f"  memory   about {gib(need)} per run ({label}); {have}" for label, need in classes.items()]


def memory_problems(runs) -> list[str]:
    """A problem per distinct run class that needs more memory than is available (none if unknown)."""
    total, where = machine_bytes()
    if not total:
        return []
    problems: dict[str, str] = {}
    for config in runs:
        label = run_class(config)
        if label in problems:
            continue
        need = run_bytes(config)
        if need > total:
            problems[label] = (
                f"'grid.shape': a run on a {label} needs about {gib(need)} of memory (about {BYTES_PER_POINT} "
                f"bytes per grid point, plus {BYTES_PER_SNAPSHOT_POINT} per point per kept field snapshot), and "
                f"{gib(total)} is available ({where}); use a smaller grid, a longer output.field_interval, or "
                f"set {MEMORY_ENV} if the runs execute on computers with more memory"
            )
    return list(problems.values())
