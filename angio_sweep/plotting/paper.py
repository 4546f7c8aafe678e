"""Figs 11-13 side by side: f at one time over the x-trajectories, one column per run (e.g. mu = 1, 10, 100)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from ._common import (
    F_LABEL,
    PANEL_WIDTH,
    cells_at,
    colorbar,
    draw_cells,
    draw_field,
    fit_lines,
    grid_size,
    nearest_time,
    new_figure,
    parameter_text,
    run_parameters,
    status_text,
    suptitle,
    unsaved_note,
)
from .cells import T_MAX, draw_x_trajectories, plotted_until

F_TIME = 30.0  # Figs 11-13 show f at t = 30


def varying(runs: Sequence[xr.Dataset]) -> tuple[list[dict], dict]:
    """Per run, the parameters that differ between the runs; and those all runs share."""
    params = [run_parameters(ds) for ds in runs]
    keys = list(dict.fromkeys(k for p in params for k in p))
    differ = [k for k in keys if len({str(p.get(k)) for p in params}) > 1]
    shared = {k: params[0][k] for k in keys if k not in differ and k in params[0]}
    return [{k: p.get(k) for k in differ} for p in params], shared


def fields_with_trajectories(
    runs: Sequence[xr.Dataset], time: float | None = F_TIME, t_max: float | None = T_MAX
) -> Figure:
    """Top row f at ``time`` (nearest saved; None: each run's last) with the cells; bottom row x of every
    cell up to ``t_max`` (or the run's end). Titles give the times shown; a ``time`` not saved is said.

    The columns share the colour scale [0, 1] and the x-trajectory axes, so a
    column differs from its neighbour only where the runs do.
    """
    columns, shared = varying(runs)
    fig = new_figure(*grid_size(len(runs), 2))
    shown, until = [], []
    axes = np.array(fig.subplots(2, len(runs), squeeze=False, sharey="row"))
    for top, bottom, ds, label in zip(axes[0], axes[1], runs, columns):
        t = nearest_time(ds["f"], time) if time is not None else float(ds["time"].values[-1])
        shown.append(t)
        until.append(plotted_until(ds, t_max))
        image = draw_field(top, ds["f"].sel(time=t))
        draw_cells(top, cells_at(ds, t)[0])
        failure = status_text(ds)
        top.set_title(
            fit_lines(f"{parameter_text(label)}: f at t = {t:g}" + (f"\n{failure}" if failure else ""), PANEL_WIDTH, 9),
            fontsize=9,
        )
        draw_x_trajectories(bottom, ds, t_max)
        bottom.set_title(f"{parameter_text(label)}: x of every cell to t = {until[-1]:g}", fontsize=9)
    for ax in axes[:, 1:].ravel():
        ax.set_ylabel("")
    colorbar(fig, image, list(axes[0]), F_LABEL, len(runs))
    f_at = f"t = {shown[0]:g}" if len(set(shown)) == 1 else "the time in each title"
    x_to = f"t = {until[0]:g}" if len(set(until)) == 1 else "the time in each title"
    title = f"{runs[0].attrs.get('name', '')}: f at {f_at} and x(t) up to {x_to}; {parameter_text(shared)}"
    notes = {unsaved_note(ds["time"].values, time) for ds in runs} - {""}
    suptitle(fig, "\n".join([title, *sorted(notes)]))
    return fig
