"""What a run can be measured by, known from its configuration alone: metric names and saved times.

The names of ``analysis.metrics``' scalar metrics and of the run files' per-snapshot
variables, and the times a run saves, so that loading an experiment file (``[explore]``)
can refuse an unknown metric or a time that is not saved before anything runs, without
importing the analysis layer above. ``analysis.scalars`` re-exports them.
"""

from __future__ import annotations

import numpy as np

from ..config.errors import did_you_mean

# the scalar metrics of analysis.metrics.compute_metrics (one value per run and time)
SCALAR_METRICS = (
    "vessel_area",
    "vessel_area_growth",
    "vessel_length",
    "branch_points",
    "vessel_segments",
    "leading_x",
    "mean_x",
    "path_speed",
    "mean_pairwise_distance",
    "radius_of_gyration",
    "mean_distance_to_point",
    "mean_speed",
)


# metrics on the cell snapshots (``cell_time``); the others are on the field snapshots (``time``)
CELL_METRICS = (
    "leading_x",
    "mean_x",
    "path_speed",
    "mean_pairwise_distance",
    "radius_of_gyration",
    "mean_distance_to_point",
    "mean_speed",
)
# the per-snapshot variables of one value each that every run file holds (simulation's dataset: its
# diagnostics, steps and clocks), all on the field snapshots; tests/cli/test_input_faults.py keeps it in step
RUN_SCALARS = ("mass", "energy", "f_min", "f_max", "h_max", "n_support", "step", "elapsed", "elapsed_cpu")


def saved_times(config, dim: str = "time") -> np.ndarray:
    """The times a run of ``config`` saves: field snapshots (``time``) or cell snapshots (``cell_time``).

    Every ``interval / dt`` steps from step 0, and the last step (as the simulation's recorder takes them).
    """
    interval = config.output.field_interval if dim == "time" else config.output.cell_interval
    n, dt = config.time.steps, config.time.dt
    every = max(1, int(round(interval / dt)))
    return np.unique(np.r_[np.arange(0, n + 1, every), n]) * dt


def measure_problem(name: str, t: float, config) -> tuple[str, str] | None:
    """(key, why) if no run of ``config`` can give ``name`` at time ``t``: known from the configuration alone."""

    if name not in SCALAR_METRICS and name not in RUN_SCALARS:
        return "metric", (
            f"unknown metric {name!r}{did_you_mean(name, SCALAR_METRICS + RUN_SCALARS)}; expected "
            f"one of {', '.join(SCALAR_METRICS)}, or a per-snapshot variable of the run files "
            f"({', '.join(RUN_SCALARS)})"
        )
    dim = "cell_time" if name in CELL_METRICS else "time"
    times = saved_times(config, dim)
    if not np.any(np.abs(times - t) <= 1e-6 * max(1.0, abs(t))):
        key = "output.cell_interval" if dim == "cell_time" else "output.field_interval"
        interval = config.output.cell_interval if dim == "cell_time" else config.output.field_interval
        return "time", (
            f"no {'cell' if dim == 'cell_time' else 'field'} snapshot at t = {t:g} for {name}: the "
            f"runs save one every {key} = {interval:g} from 0 to time.t_end = {config.time.t_end:g}"
        )
    return None
