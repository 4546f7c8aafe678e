"""Faceted f snapshots across any sweep: rows and columns chosen from the sweep dims, failed runs marked."""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from ._common import (
    F_LABEL,
    SEED,
    colorbar,
    coord_label,
    draw_cells,
    draw_field,
    extent,
    failure_text,
    fix_dims,
    fmt,
    grid_size,
    mark_empty,
    nearest_time,
    new_figure,
    parameter_text,
    suptitle,
    sweep_dims,
    unsaved_note,
)

FACET_WIDTH = 2.6  # inches per facet: a 4 x 4 grid stays on a screen


def default_facets(
    sweep: xr.Dataset, rows: str | None = None, cols: str | None = None, prefer: tuple = ("mu", "M")
) -> tuple:
    """(rows, cols): the given ones, else the ``prefer`` dims (mu x M) when swept, else the first sweep dims
    (the seed last). A results folder passes the dims of its mu and M axes, whatever their names."""
    dims = sweep_dims(sweep)
    ranked = [d for d in prefer if d in dims] + [d for d in dims if d not in (*prefer, SEED)]
    ranked += [SEED] if SEED in dims else []
    free = [d for d in ranked if d not in (rows, cols)]
    if rows is None and cols is None:
        return (ranked[0], ranked[1]) if len(ranked) > 1 else (None, ranked[0] if ranked else None)
    if cols is None:
        return rows, (free[0] if free else None)
    if rows is None:
        return (free[0] if free else None), cols
    return rows, cols


def _labels(sweep: xr.Dataset, dim: str | None) -> list:
    return [None] if dim is None else list(sweep[dim].values)


def _why_empty(point: xr.Dataset, f: xr.DataArray | None, t: float, failure_time=None) -> str | None:
    """Text for a panel without a field: 'failed at t = 3.2: <reason>', 'missing', or 'no f at t = ...';
    None if drawable."""
    status = str(point["status"].values.item())
    if status != "completed":
        reason = str(point["failure_reason"].values.item()) if "failure_reason" in point else ""
        return failure_text(status, failure_time, reason)
    if f is None or not np.isfinite(f.values).all():
        return f"no f saved at t = {t:g}"
    return None


def _panel(ax, sweep: xr.Dataset, point: dict, t: float, failure_times: xr.DataArray | None = None) -> None:
    """One facet: f and the cells at time ``t``, or the reason there is none."""
    where = {k: v for k, v in point.items() if k is not None}
    at = sweep.sel(where)
    f = at["f"].sel(time=t).load() if "f" in at and np.isfinite(t) else None
    ax.set_title(parameter_text(where), fontsize=9)
    when = None
    if failure_times is not None:
        held = {k: v for k, v in scalar_labels(sweep).items() if k in failure_times.dims}
        when = float(failure_times.sel({**held, **where}).values)
    reason = _why_empty(at, f, t, when)
    if reason is not None:
        mark_empty(ax, reason)
        if "x" in sweep.coords and "y" in sweep.coords:  # an empty panel keeps the domain's axes and units
            ax.set_xlabel(coord_label(sweep, "x"))
            ax.set_ylabel(coord_label(sweep, "y"))
            x0, x1, y0, y1 = extent(sweep["x"] * sweep["y"])
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
        return
    draw_field(ax, f)
    t_cells = nearest_time(at["position"], t, "cell_time")
    draw_cells(ax, at["position"].sel(cell_time=t_cells).transpose("cell", "axis").values)


def scalar_labels(sweep: xr.Dataset) -> dict:
    """The labels of the sweep dims held fixed in ``sweep`` (0-d coordinates)."""
    return {k: c.values.item() for k, c in sweep.coords.items() if c.ndim == 0}


def facet_snapshots(
    sweep: xr.Dataset,
    rows: str | None = None,
    cols: str | None = None,
    time: float | None = None,
    select: dict | None = None,
    requested: float | None = None,
    failure_times: xr.DataArray | None = None,
) -> Figure:
    """A grid of f snapshots at ``time`` (default: the last saved): one row per ``rows`` label, one column per ``cols``.

    Every other sweep dim is held at ``select[dim]`` or its first label (named in
    the title). All panels share the colour scale [0, 1]: one colour bar serves all.
    A run that did not complete is a grey panel saying 'failed at t = <its failure_time>: <reason>'
    (``failure_times``: over the sweep dims, e.g. ``Collection.failure_times()``); ``requested``: the
    time asked for, named in the title when it is not a saved one.
    """
    rows, cols = default_facets(sweep, rows, cols)
    for dim in (rows, cols):
        if dim is not None and dim not in sweep_dims(sweep):
            raise ValueError(
                f"'{dim}' is not a sweep dimension; the sweep has: {', '.join(sweep_dims(sweep)) or 'none'}"
            )
    sweep, fixed = fix_dims(sweep, sweep_dims(sweep), (rows, cols), select)
    t = (
        nearest_time(sweep, time if time is not None else float(sweep["time"].values[-1]))
        if "time" in sweep
        else float("nan")
    )
    row_labels, col_labels = _labels(sweep, rows), _labels(sweep, cols)
    fig = new_figure(*grid_size(len(col_labels), len(row_labels), FACET_WIDTH))
    axes = np.array(fig.subplots(len(row_labels), len(col_labels), squeeze=False, sharex=True, sharey=True))
    for i, r in enumerate(row_labels):
        for j, c in enumerate(col_labels):
            _panel(axes[i, j], sweep, {rows: r, cols: c}, t, failure_times)
    for ax in axes.ravel():
        ax.label_outer()
    image = next((ax.images[0] for ax in axes.ravel() if ax.images), None)
    if image is not None:
        colorbar(fig, image, list(axes.ravel()), F_LABEL, len(col_labels))
    name = sweep.attrs.get("name", sweep.attrs.get("sweep_experiment", "sweep"))
    held = f"; {parameter_text(fixed)}" if fixed else ""
    layout = " x ".join(d for d in (rows, cols) if d is not None)
    done = bool((sweep["status"] == "completed").any())
    when = f"at t = {fmt(t)}" if np.isfinite(t) else "(no snapshot saved)"
    title = f"f and cells {when} - {name}: {layout}{held}" + ("" if done else "; no run completed")
    note = unsaved_note(sweep["time"].values, requested if requested is not None else time) if "time" in sweep else ""
    suptitle(fig, title + (f"\n{note}" if note else ""))
    return fig
