"""Cell trajectory figures: x of every cell over time (Fig 7), ODE minus PDE per cell (Fig 8)."""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib import colormaps
from matplotlib.figure import Figure

from ..analysis import metrics
from ._common import coord_label, new_figure, parameter_text, run_parameters, run_title, suptitle, units_label

T_MAX = 20.0  # Figs 7 and 11-13 plot the trajectories up to t = 20


def cell_colours(n: int) -> np.ndarray:
    """One colour per cell, the same cell the same colour in every figure (tab20, then cycled)."""
    return colormaps["tab20"](np.arange(n) % 20)


def cell_x(ds: xr.Dataset, t_max: float | None = T_MAX) -> xr.DataArray:
    """x(cell_time, cell) up to ``t_max`` (None: all): the values a trajectory figure plots."""
    x = ds["position"].sel(axis="x", drop=True)
    if t_max is not None:
        x = x.sel(cell_time=slice(None, t_max))
    return x.rename("x").assign_attrs(ds["position"].attrs)


WALL_MARGIN = 0.04  # share of the domain's x range left free beyond each wall


def domain_x(ds: xr.Dataset) -> tuple[float, float]:
    """The domain's x range: the outer edges of the first and last grid cells."""
    c = ds["x"].values
    half = 0.5 * (c[1] - c[0]) if c.size > 1 else 0.5
    return float(c[0] - half), float(c[-1] + half)


def plotted_until(ds: xr.Dataset, t_max: float | None = T_MAX) -> float:
    """The last cell time a trajectory plot up to ``t_max`` shows: t_max, or the run's end if it ended before."""
    return float(cell_x(ds, t_max)["cell_time"].values[-1])


def draw_x_trajectories(ax, ds: xr.Dataset, t_max: float | None = T_MAX) -> None:
    """One line per cell: x against time; y limits are the domain's x range, so runs compare.

    The limits leave ``WALL_MARGIN`` of the range beyond each wall, shaded grey: a
    cell held at a wall is a line at the edge of the white band, not on the frame.
    """
    x = cell_x(ds, t_max)
    for colour, cell in zip(cell_colours(x.sizes["cell"]), x["cell"].values):
        ax.plot(x["cell_time"].values, x.sel(cell=cell).values, color=colour, linewidth=1.0)
    ax.set_xlabel(coord_label(x, "cell_time"))
    ax.set_ylabel(units_label("x", x.attrs))
    lo, hi = domain_x(ds)
    pad = WALL_MARGIN * (hi - lo)
    ax.axhspan(lo - pad, lo, color="0.88", zorder=0, linewidth=0)  # outside the domain: grey
    ax.axhspan(hi, hi + pad, color="0.88", zorder=0, linewidth=0)
    ax.set_ylim(lo - pad, hi + pad)
    ax.margins(x=0.02)
    ax.grid(alpha=0.3)


def x_trajectories(ds: xr.Dataset, t_max: float | None = T_MAX) -> Figure:
    """x of every cell up to ``t_max`` (Fig 7): who leads, who follows, who stalls."""
    fig = new_figure(6.4, 4.2)
    ax = fig.subplots()
    draw_x_trajectories(ax, ds, t_max)
    until = plotted_until(ds, t_max)
    ax.set_title(f"{ds.sizes['cell']} cells, one line each, t = 0 to {until:g} (grey: beyond the walls)", fontsize=9)
    suptitle(fig, run_title(ds, "x of every cell"), fontsize=10)
    return fig


def paired_values(ds_a: xr.Dataset, ds_b: xr.Dataset) -> xr.Dataset:
    """Per-cell x_a - x_b and |x_a - x_b| over the shared cell_time (``metrics.paired_difference``).

    A paired difference means the same cells under the same noise, so the seeds must agree.
    """
    seed_a, seed_b = run_parameters(ds_a).get("seed"), run_parameters(ds_b).get("seed")
    if seed_a != seed_b:
        raise ValueError(f"a paired difference needs runs with the same seed, got seeds {seed_a} and {seed_b}")
    a, b = xr.align(ds_a["position"], ds_b["position"], join="inner")
    return metrics.paired_difference(a, b)


def paired_difference(ds_a: xr.Dataset, ds_b: xr.Dataset, names=("ODE", "PDE"), t_max: float | None = None) -> Figure:
    """Fig 8: per cell, x in run a minus x in run b (signed), and the distance between its two positions.

    ``names`` say what a and b are (default: a the ODE model M = 0, b the PDE
    model, as in the paper); the title adds the parameters in which they differ.
    """
    diff = paired_values(ds_a, ds_b)
    if t_max is not None:
        diff = diff.sel(cell_time=slice(None, t_max))
    fig = new_figure(10.0, 4.4)
    axes = fig.subplots(1, 2, sharex=True)
    t = diff["cell_time"].values
    colours = cell_colours(diff.sizes["cell"])
    a, b = names
    for name, ax, text, title in (
        ("x_difference", axes[0], f"x_{a} - x_{b}", "signed difference of x"),
        ("position_difference", axes[1], f"|X_{a} - X_{b}|", "distance between the two positions (x, y)"),
    ):
        for colour, cell in zip(colours, diff["cell"].values):
            ax.plot(t, diff[name].sel(cell=cell).values, color=colour, linewidth=1.0)
        ax.set_xlabel(coord_label(ds_a["position"], "cell_time"))
        ax.set_ylabel(units_label(text, diff[name].attrs))
        ax.set_title(f"{title}, one line per cell", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].axhline(0.0, color="black", linewidth=0.8)
    params_a, params_b = run_parameters(ds_a), run_parameters(ds_b)
    shared = {k: v for k, v in params_a.items() if params_b.get(k) == v}
    only = [parameter_text({k: v for k, v in p.items() if k not in shared}) for p in (params_a, params_b)]
    suptitle(
        fig,
        f"{a} ({only[0]}) minus {b} ({only[1]}), same initial cells and noise: {parameter_text(shared)}",
        fontsize=10,
    )
    return fig


def trajectory_table(ds: xr.Dataset, t_max: float | None = T_MAX):
    """The x(t) of every cell as a wide table (rows cell_time, a column per cell), for a CSV sidecar."""
    return cell_x(ds, t_max).to_pandas().rename(columns=lambda c: f"x_cell_{c}")
