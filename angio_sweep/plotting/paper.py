"""Figs 11-13 side by side: f at one time over the x-trajectories, one column per run (e.g. mu = 1, 10, 100)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from ._common import (F_LABEL, cells_at, colorbar, draw_cells, draw_field, grid_size, nearest_time, new_figure,
                      parameter_text, run_parameters, status_text)
from .cells import T_MAX, draw_x_trajectories

F_TIME = 30.0  # Figs 11-13 show f at t = 30


def varying(runs: Sequence[xr.Dataset]) -> tuple[list[dict], dict]:
    """Per run, the parameters that differ between the runs; and those all runs share."""
    params = [run_parameters(ds) for ds in runs]
    keys = list(dict.fromkeys(k for p in params for k in p))
    differ = [k for k in keys if len({str(p.get(k)) for p in params}) > 1]
    shared = {k: params[0][k] for k in keys if k not in differ and k in params[0]}
    return [{k: p.get(k) for k in differ} for p in params], shared


def fields_with_trajectories(runs: Sequence[xr.Dataset], time: float = F_TIME, t_max: float | None = T_MAX) -> Figure:
    """Top row f at ``time`` (nearest saved) with the cells; bottom row x of every cell up to ``t_max``.

    The columns share the colour scale [0, 1] and the x-trajectory axes, so a
    column differs from its neighbour only where the runs do.
    """
    columns, shared = varying(runs)
    fig = new_figure(*grid_size(len(runs), 2))
    axes = np.array(fig.subplots(2, len(runs), squeeze=False, sharey="row"))
    for top, bottom, ds, label in zip(axes[0], axes[1], runs, columns):
        t = nearest_time(ds["f"], time)
        image = draw_field(top, ds["f"].sel(time=t))
        draw_cells(top, cells_at(ds, t)[0])
        failure = status_text(ds)
        top.set_title(f"{parameter_text(label)}: f at t = {t:g}" + (f"\n{failure}" if failure else ""), fontsize=9)
        draw_x_trajectories(bottom, ds, t_max)
        bottom.set_title(f"{parameter_text(label)}: x of every cell", fontsize=9)
    for ax in axes[:, 1:].ravel():
        ax.set_ylabel("")
    colorbar(fig, image, list(axes[0]), F_LABEL, len(runs))
    upto = f" up to t = {t_max:g}" if t_max is not None else ""
    fig.suptitle(f"{runs[0].attrs.get('name', '')}: f at t = {time:g} and x(t){upto}; {parameter_text(shared)}")
    return fig
