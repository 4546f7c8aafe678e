"""One number per run and time: a scalar metric of ``analysis.metrics`` or a per-snapshot variable of the run file.

Shared by the sensitivity indices and the transition search, which both need
"the value of this metric in that run at that time" and nothing else.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..sweep.runfile import open_run, read_run, run_path

# the scalar metrics of analysis.metrics.compute_metrics (one value per run and time)
SCALAR_METRICS = ("vessel_area", "vessel_area_growth", "vessel_length", "branch_points", "vessel_segments",
                  "leading_x", "mean_x", "path_speed", "mean_pairwise_distance", "radius_of_gyration",
                  "mean_distance_to_point", "mean_speed")


# metrics on the cell snapshots (``cell_time``); the others are on the field snapshots (``time``)
CELL_METRICS = ("leading_x", "mean_x", "path_speed", "mean_pairwise_distance", "radius_of_gyration",
                "mean_distance_to_point", "mean_speed")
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
    from ..config.messages import did_you_mean

    if name not in SCALAR_METRICS and name not in RUN_SCALARS:
        return "metric", (f"unknown metric {name!r}{did_you_mean(name, SCALAR_METRICS + RUN_SCALARS)}; expected "
                          f"one of {', '.join(SCALAR_METRICS)}, or a per-snapshot variable of the run files "
                          f"({', '.join(RUN_SCALARS)})")
    dim = "cell_time" if name in CELL_METRICS else "time"
    times = saved_times(config, dim)
    if not np.any(np.abs(times - t) <= 1e-6 * max(1.0, abs(t))):
        key = "output.cell_interval" if dim == "cell_time" else "output.field_interval"
        interval = config.output.cell_interval if dim == "cell_time" else config.output.field_interval
        return "time", (f"no {'cell' if dim == 'cell_time' else 'field'} snapshot at t = {t:g} for {name}: the "
                        f"runs save one every {key} = {interval:g} from 0 to time.t_end = {config.time.t_end:g}")
    return None


def check_names(names, variables) -> None:
    """ValueError naming the first name that is neither a scalar metric nor one of ``variables``."""
    unknown = [n for n in names if n not in variables and n not in SCALAR_METRICS]
    if unknown:
        raise ValueError(f"unknown metric {unknown[0]!r}; expected one of {', '.join(SCALAR_METRICS)}, or a "
                         f"per-snapshot variable of the run files ({', '.join(map(str, variables))})")


def value_at(da: xr.DataArray, t: float) -> float:
    """The value at saved time ``t`` (``time`` or ``cell_time``); ValueError if ``t`` was not saved."""
    tdim = next(d for d in da.dims if d in ("time", "cell_time"))
    times = da[tdim].values
    k = int(np.argmin(np.abs(times - t)))
    if abs(times[k] - t) > 1e-6 * max(1.0, abs(t)):
        raise ValueError(f"no snapshot at t = {t:g} (saved times from {times[0]:g} to {times[-1]:g})")
    return float(da.isel({tdim: k}).values)


def run_values(folder, run_id: str, names, times, threshold: float = 0.5) -> np.ndarray | None:
    """(len(names), len(times)) values of one completed run; None if it is missing or did not complete."""
    from .metrics import compute_metrics

    path = run_path(folder, run_id)
    if not Path(path).is_file():
        return None
    with open_run(path) as ds:
        if ds.attrs.get("status") != "completed":
            return None
        check_names(names, ds.data_vars)
        direct = {n: ds[n].load() for n in names if n in ds.data_vars}
    metrics = compute_metrics(read_run(path), threshold) if len(direct) < len(names) else None
    out = np.empty((len(names), len(times)))
    for m, name in enumerate(names):
        da = direct[name] if name in direct else metrics[name]
        for k, t in enumerate(times):
            out[m, k] = value_at(da, t)
    return out
