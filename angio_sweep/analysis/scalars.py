"""One number per run and time: a scalar metric of ``analysis.metrics`` or a per-snapshot variable of the run file.

Shared by the sensitivity indices and the transition search, which both need
"the value of this metric in that run at that time" and nothing else.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..sweep.measurable import CELL_METRICS, RUN_SCALARS, SCALAR_METRICS, measure_problem, saved_times
from ..sweep.runfile import open_run, read_run, run_path

__all__ = ["CELL_METRICS", "RUN_SCALARS", "SCALAR_METRICS", "measure_problem", "saved_times"]


def check_names(names, variables) -> None:
    """ValueError naming the first name that is neither a scalar metric nor one of ``variables``."""
    unknown = [n for n in names if n not in variables and n not in SCALAR_METRICS]
    if unknown:
        raise ValueError(
            f"unknown metric {unknown[0]!r}; expected one of {', '.join(SCALAR_METRICS)}, or a "
            f"per-snapshot variable of the run files ({', '.join(map(str, variables))})"
        )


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
    # deferred, start-up: metrics loads scipy and scikit-image; naming and checking scalars needs neither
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
