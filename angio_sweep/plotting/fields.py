"""Field figures of one run: f over time with the cells (Figs 1, 3, 5, 6, 10), H over time (Figs 2, 4), c (Fig 9)."""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from ._common import (
    C_CMAP,
    F_LABEL,
    H_CMAP,
    PANEL_WIDTH,
    cells_at,
    colorbar,
    default_times,
    draw_cells,
    draw_field,
    fit_lines,
    grid_size,
    nearest_time,
    new_figure,
    run_title,
    suptitle,
    units_label,
    unsaved_note,
)

H_FLOOR = 1e-4  # lowest H on the colour scale: r = a5 ln(1e4) = 0.92 length units from a lone cell


def _panel_row(n: int) -> tuple[Figure, list]:
    """A figure with one row of ``n`` square field panels and room for a colour bar and a title."""
    fig = new_figure(*grid_size(n))
    return fig, list(np.atleast_1d(fig.subplots(1, n, sharex=True, sharey=True)))


def _times(ds: xr.Dataset, times) -> list[float]:
    """The saved field times nearest to ``times`` (default: four spread over the run), each once."""
    if times is None:
        return default_times(ds)
    return sorted({nearest_time(ds["f"], float(t)) for t in times})


def _title(ds: xr.Dataset, what: str, times) -> str:
    """The run's title, and a line when a requested time was not saved (the figure shows the nearest)."""
    note = unsaved_note(ds["time"].values, times)
    return run_title(ds, what) + (f"\n{note}" if note else "")


def field_snapshots(ds: xr.Dataset, times=None) -> Figure:
    """f at ``times`` with the cells on top, on the fixed scale [0, 1] so panels and runs compare.

    The cells are drawn at the cell_time nearest to each field time (cells are
    usually saved more often than fields, so that is the same time).
    """
    requested, times = times, _times(ds, times)
    fig, axes = _panel_row(len(times))
    for ax, t in zip(axes, times):
        image = draw_field(ax, ds["f"].sel(time=t))
        positions, t_cells = cells_at(ds, t)
        draw_cells(ax, positions)
        ax.set_title(f"t = {t:g}" + ("" if np.isclose(t_cells, t) else f" (cells at t = {t_cells:g})"))
        ax.label_outer()
    colorbar(fig, image, axes, F_LABEL, len(axes))
    suptitle(fig, _title(ds, "f and cells over time", requested))
    return fig


def cell_kernel_field(ds: xr.Dataset, t: float) -> xr.DataArray:
    """H(x, y) = sum_i exp(-|x - x_i| / a5) at the cells' positions nearest to ``t`` (eq 3.3).

    For runs that did not save H. The model cuts each cell's kernel off where it
    falls below h_tol / N (``h_cutoff_radius``); the full sum differs from the
    solver's H by at most h_tol, far below anything a colour map shows.
    """
    positions, _ = cells_at(ds, t)
    a5 = float(ds.attrs["param_a5"])
    x, y = ds["x"].values[None, :], ds["y"].values[:, None]  # (y, x): the layout of the run's fields
    values = np.zeros((y.size, x.size))
    for px, py in positions[:, :2]:  # a cell at a time: memory of one field, whatever the number of cells
        values += np.exp(-np.hypot(x - px, y - py) / a5)
    return xr.DataArray(
        values, dims=("y", "x"), coords={"y": ds["y"], "x": ds["x"]}, attrs={"long_name": "cell kernel H", "units": "1"}
    )


def h_snapshots(ds: xr.Dataset, times=None) -> Figure:
    """H at ``times``: the saved H, or H recomputed from the cell positions when it was not saved.

    On a log scale from ``H_FLOOR`` to the largest H of the panels: H falls off as
    exp(-r / a5) with a5 = 0.1, so on a linear scale each cell is one bright pixel
    and the figure shows nothing; on the log scale each cell is a disc whose radius
    is where H = H_FLOOR, and overlapping cells (H > 1) still read brighter.
    """
    requested, times = times, _times(ds, times)
    saved = "H" in ds
    fields = [ds["H"].sel(time=t) if saved else cell_kernel_field(ds, t) for t in times]
    vmax = max(float(np.nanmax(h.values)) for h in fields)
    norm = LogNorm(vmin=H_FLOOR, vmax=max(vmax, 10 * H_FLOOR))
    fig, axes = _panel_row(len(times))
    for ax, t, h in zip(axes, times, fields):
        image = draw_field(ax, h.clip(min=H_FLOOR), cmap=H_CMAP, norm=norm)
        ax.set_title(f"t = {t:g}")
        ax.label_outer()
    colorbar(fig, image, axes, "H = sum_i exp(-|x - x_i| / a5), log scale", len(axes))
    source = "saved" if saved else "recomputed from the cell positions"
    suptitle(fig, _title(ds, f"cell kernel H over time ({source})", requested))
    return fig


def _vegf_text(ds: xr.Dataset) -> str:
    """The VEGF profile in words, from the run's vegf_* attributes."""
    kind = ds.attrs.get("vegf_kind", "?")
    if kind == "linear":
        return f"linear, c = {ds.attrs.get('vegf_offset', 0):g} + {ds.attrs.get('vegf_slope')} . x"
    if kind == "gaussian":
        return (
            f"Gaussian source at {ds.attrs.get('vegf_centre')}, amplitude {ds.attrs.get('vegf_amplitude'):g}, "
            f"rate {ds.attrs.get('vegf_rate'):g}"
        )
    return "no VEGF (c = 0)" if kind == "none" else kind


def vegf_figure(ds: xr.Dataset) -> Figure:
    """The VEGF field c with labelled contour lines (Fig 9): where the cells are drawn to."""
    c = ds["c"]
    lo, hi = float(c.min()), float(c.max())
    constant = np.isclose(lo, hi)
    fig = new_figure(PANEL_WIDTH + 2.0, PANEL_WIDTH + 0.9)
    ax = fig.subplots()
    image = draw_field(ax, c, cmap=C_CMAP, vmin=lo, vmax=hi if not constant else lo + 1.0)
    if not constant:
        lines = ax.contour(
            c["x"].values, c["y"].values, c.transpose("y", "x").values, levels=8, colors="white", linewidths=0.7
        )
        ax.clabel(lines, fontsize=7, fmt="%g")
    else:
        ax.text(0.5, 0.5, f"c = {lo:g} everywhere", transform=ax.transAxes, ha="center", color="white")
    colorbar(fig, image, ax, units_label("c (VEGF)", c.attrs))
    ax.set_title(fit_lines(_vegf_text(ds), PANEL_WIDTH, 8), fontsize=8)
    suptitle(fig, run_title(ds, "VEGF c"), fontsize=9)
    return fig
