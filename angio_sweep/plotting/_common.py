"""Shared pieces of every figure: a pyplot-free Agg figure, labels from ``units``, titles, fields, cells.

Figures are ``matplotlib.figure.Figure`` objects with their own Agg canvas, never
pyplot figures: nothing registers with pyplot's global figure list, so a
long sweep of plots leaks no memory and tests cannot see each other's figures,
and importing this package selects no backend.
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..sweep.atomic import write_atomic

F_CMAP = "viridis"  # perceptually uniform: equal steps of f read as equal steps of colour
H_CMAP = "magma"
C_CMAP = "cividis"
CELL_STYLE = {"s": 16, "c": "#ff3b30", "edgecolors": "white", "linewidths": 0.7, "zorder": 3}
F_LABEL = "f (fibronectin: 1 intact matrix, 0 vessel)"
PANEL_WIDTH = 3.2  # inches per field panel: a 256 x 256 field stays readable at 150 dpi
DPI = 150
PARAM_KEYS = ("mu", "M")  # parameters that every run title names


def new_figure(width: float, height: float) -> Figure:
    """A constrained-layout Figure on its own Agg canvas (no pyplot, no global state)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def grid_size(ncols: int, nrows: int = 1, panel: float = PANEL_WIDTH) -> tuple[float, float]:
    """Figure size for a grid of square field panels plus one colour bar on the right.

    Sized so that the panels, not the figure, set the layout: with fixed-aspect
    panels, a figure too wide leaves a gap before the colour bar, too tall a gap
    under the title. The margins are measured ones: tick labels and axis label
    left (0.65 in), colour bar with its label right (0.7 in), per row a title and
    the x tick marks (0.45 in), the x tick labels and axis label of the bottom row
    (0.35 in), the suptitle (0.45 in).
    """
    return ncols * (panel + 0.22) + 1.35, nrows * (panel + 0.45) + 0.8


def colorbar(fig: Figure, image, axes, label: str, ncols: int = 1):
    """A colour bar right of ``axes`` (one or a grid) at the height of one row of panels.

    The pad is a fraction of the parents' width, so it is divided by the number of
    columns: matplotlib's default (0.05) leaves an inch of space beside a wide row.
    """
    rows = max(1, len(np.atleast_1d(axes)) // ncols)
    return fig.colorbar(image, ax=axes, label=label, pad=0.05 / ncols, shrink=0.85 if rows == 1 else 0.6)


def save(fig: Figure, path, dpi: int = DPI, **savefig):
    """Write ``fig`` (format from the suffix) atomically and return the path: a failed write (a full disk)
    leaves the figure that was there, or none, never a truncated one."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=fmt, **savefig), durable=False)
    return path


def save_table(frame, path) -> Path:
    """A figure's table (a DataFrame) as CSV, atomically."""
    return write_atomic(path, lambda tmp: frame.to_csv(tmp), durable=False)


# --- labels ------------------------------------------------------------------------------


def units_label(name: str, attrs: dict) -> str:
    """``name [units]``: the model's unit where the file names one (``model_units``: CF units are "1" for the
    nondimensional model), else ``units``; a dimensionless quantity gets no brackets."""
    units = attrs.get("model_units") or attrs.get("units", "")
    return f"{name} [{units}]" if units and units != "1" else name


def coord_label(da: xr.DataArray, dim: str) -> str:
    """Axis label of a coordinate, e.g. ``x [length unit]`` or ``t [time unit]``."""
    symbol = "t" if dim in ("time", "cell_time") else dim
    return units_label(symbol, da[dim].attrs)


def fmt(value) -> str:
    """A parameter value as a short label: 10.0 -> '10', 0.001 -> '0.001', 'tumour' -> 'tumour'."""
    if isinstance(value, (float, np.floating)):
        return f"{float(value):g}"
    if isinstance(value, np.generic):
        return str(value.item())
    return str(value)


def wrap(text: str, width: int = 40) -> str:
    """``text`` in lines of at most ``width`` characters, broken between phrases (``phrase_lines``)."""
    return "\n".join(part for line in text.splitlines() for part in phrase_lines(line, width)) or text


_PHRASE_END = re.compile(r"(?<=[,;:]) |(?<=\)) | (?=- )| (?=\()")  # after , ; : and ), before - and (


def phrase_lines(line: str, width: int) -> list[str]:
    """``line`` packed into lines of at most ``width`` characters, broken after a comma, semicolon, colon or
    closing parenthesis, or before a dash or an opening one, so that "mu = 10" or "(256x256 grid)" stay
    whole; a phrase longer than a line is broken between words."""
    lines: list[str] = []
    current = ""
    for phrase in _PHRASE_END.split(line):
        candidate = f"{current} {phrase}" if current else phrase
        if len(candidate) <= width or not current:
            current = candidate
        else:
            lines.append(current)
            current = phrase
        if len(current) > width:  # a phrase longer than a line
            *full, current = textwrap.wrap(current, width) or [""]
            lines.extend(full)
    if current or not lines:
        lines.append(current)
    return lines


def fit_lines(text: str, width_in: float, fontsize: float) -> str:
    """``text`` wrapped, line by line, to ``width_in`` inches of ``fontsize``-pt text.

    A figure title wider than its figure is clipped at both edges (constrained
    layout does not shrink it): titles go through this. The average glyph of
    DejaVu Sans is about 0.55 em wide; 0.6 em keeps a margin.
    """
    chars = max(12, int(width_in * 72 / (0.6 * fontsize)))
    return "\n".join(part for line in text.splitlines() for part in phrase_lines(line, chars))


def suptitle(fig: Figure, text: str, fontsize: float = 12):
    """The figure's title, wrapped so that it never runs past the figure's edges."""
    return fig.suptitle(fit_lines(text, 0.96 * fig.get_figwidth(), fontsize), fontsize=fontsize)


def panel_title(ax, text: str, fontsize: float = 9) -> None:
    """An axes title wrapped to the axes' width (in inches, from its position in the figure)."""
    fig = ax.get_figure()
    width = ax.get_position().width * fig.get_figwidth()
    ax.set_title(fit_lines(text, max(width, 1.2), fontsize), fontsize=fontsize)


# --- what a dataset shows ----------------------------------------------------------------


def scalar_coords(ds: xr.Dataset) -> dict:
    """The sweep coordinates of one point of a combined dataset (0-d coordinates)."""
    return {
        name: coord.values.item()
        for name, coord in ds.coords.items()
        if coord.ndim == 0 and name not in ("time", "cell_time")
    }


def run_parameters(ds: xr.Dataset) -> dict:
    """mu, M, seed and any sweep coordinates of a run (sweep coordinates win over attributes)."""
    params = {key: ds.attrs[f"param_{key}"] for key in PARAM_KEYS if f"param_{key}" in ds.attrs}
    if "seed" in ds.attrs:
        params["seed"] = ds.attrs["seed"]
    params.update(scalar_coords(ds))
    return params


def parameter_text(params: dict) -> str:
    return ", ".join(f"{k} = {fmt(v)}" for k, v in params.items())


def failure_text(status: str, failure_time=None, reason: str = "") -> str:
    """'failed at t = 3.2: f left [-0.5, 1.5]' (no time when it is unknown), '' for a completed run."""
    if status == "completed":
        return ""
    try:
        when = float(failure_time)
    except (TypeError, ValueError):
        when = float("nan")
    at = f" at t = {when:g}" if np.isfinite(when) else ""
    return f"{status or 'missing'}{at}" + (f": {reason}" if reason else "")


def status_text(ds: xr.Dataset) -> str:
    """'' for a completed run, else e.g. 'FAILED at t = 3.2: f left [-0.5, 1.5]'."""
    status = str(ds.attrs.get("status", "completed"))
    text = failure_text(status, ds.attrs.get("failure_time"), str(ds.attrs.get("failure_reason", "")))
    return text[: len(status)].upper() + text[len(status) :] if text else ""


def run_title(ds: xr.Dataset, what: str) -> str:
    """'<what> -- <experiment>: mu = 10, M = 1, seed = 0 (256 x 256 grid)' plus a failure line."""
    name = ds.attrs.get("name", ds.attrs.get("sweep_experiment", "run"))
    grid = " x ".join(str(ds.sizes[a]) for a in ("x", "y", "z") if a in ds.sizes)
    title = f"{what} - {name}: {parameter_text(run_parameters(ds))} ({grid} grid)"
    failure = status_text(ds)
    return f"{title}\n{failure}" if failure else title


# --- time --------------------------------------------------------------------------------


def nearest_time(da: xr.DataArray, t: float, dim: str = "time") -> float:
    """The coordinate value of ``dim`` nearest to ``t``."""
    values = da[dim].values
    return float(values[np.abs(values - t).argmin()])


def is_saved(values, t: float) -> bool:
    """Whether ``t`` is one of the saved times ``values`` (to a relative 1e-6)."""
    values = np.asarray(values, dtype=float)
    return bool(values.size) and bool(np.any(np.abs(values - t) <= 1e-6 * max(1.0, abs(t))))


def unsaved_note(values, requested) -> str:
    """'' when every requested time is saved, else e.g. 'NOT SAVED: t = 99 (shown: t = 5)', the nearest saved."""
    values = np.asarray(values, dtype=float)
    if requested is None or not values.size:
        return ""
    missing = [float(t) for t in np.atleast_1d(requested) if not is_saved(values, float(t))]
    if not missing:
        return ""
    pairs = ", ".join(f"t = {t:g} (shown: t = {float(values[np.abs(values - t).argmin()]):g})" for t in missing)
    return f"NOT SAVED: {pairs}"


def default_times(ds: xr.Dataset, n: int = 4) -> list[float]:
    """About ``n`` saved field times, evenly spaced from the first snapshot to the last.

    With snapshots at a fixed interval, ``n + 1`` down to 2 of them at a constant
    stride (the first count of at least 3 whose stride divides the snapshots): 5 snapshots
    0, 0.5, ..., 2 give all five, not 0, 0.5, 1.5, 2; otherwise the snapshots nearest
    to ``n`` evenly spaced times.
    """
    saved = ds["time"].values
    intervals = len(saved) - 1
    steps = np.diff(saved)
    if intervals >= 1 and np.allclose(steps, steps[0], rtol=1e-6):
        for m in range(min(n + 1, intervals + 1), min(3, intervals + 1) - 1, -1):  # 2 panels only of 2 snapshots
            if intervals % (m - 1) == 0:
                return [float(t) for t in saved[:: intervals // (m - 1)]]
    targets = np.linspace(saved[0], saved[-1], n)
    return sorted({float(saved[np.abs(saved - t).argmin()]) for t in targets})


def cells_at(ds: xr.Dataset, t: float) -> tuple[np.ndarray, float]:
    """Cell positions (cell, axis) at the cell_time nearest to ``t``, and that time."""
    t_cells = nearest_time(ds["position"], t, "cell_time")
    return ds["position"].sel(cell_time=t_cells).transpose("cell", "axis").values, t_cells


# --- drawing -----------------------------------------------------------------------------


def extent(da: xr.DataArray) -> list[float]:
    """imshow extent [x0, x1, y0, y1] of a cell-centred (x, y) field: the cells' outer edges."""
    edges = []
    for dim in ("x", "y"):
        c = da[dim].values
        half = 0.5 * (c[1] - c[0]) if c.size > 1 else 0.5
        edges += [c[0] - half, c[-1] + half]
    return edges


def draw_field(ax, field: xr.DataArray, cmap: str = F_CMAP, vmin: float = 0.0, vmax: float = 1.0, norm=None):
    """A 2-D (x, y) field as an image, x to the right and y up, equal aspect, labelled axes.

    ``norm`` (e.g. a LogNorm) replaces the linear scale [vmin, vmax].
    """
    scale = {"norm": norm} if norm is not None else {"vmin": vmin, "vmax": vmax}
    image = ax.imshow(
        field.transpose("y", "x").values,
        origin="lower",
        extent=extent(field),
        cmap=cmap,
        interpolation="nearest",
        aspect="equal",
        **scale,
    )
    ax.set_xlabel(coord_label(field, "x"))
    ax.set_ylabel(coord_label(field, "y"))
    return image


def draw_cells(ax, positions: np.ndarray):
    """Cells as red dots with a white rim: visible on both ends of every colour map used here."""
    return ax.scatter(positions[:, 0], positions[:, 1], **CELL_STYLE)


def mark_empty(ax, text: str) -> None:
    """A grey panel saying why it has no field (a failed or missing run).

    Square like the field panels, ticks left alone: in a grid the axes are shared,
    and clearing this panel's ticks would clear every panel's.
    """
    ax.set_facecolor("#e6e6e6")
    ax.set_aspect("equal")
    ax.text(0.5, 0.5, wrap(text, 28), transform=ax.transAxes, ha="center", va="center", fontsize=9, color="#b00020")


# --- sweeps ------------------------------------------------------------------------------

SEED = "seed"


def sweep_dims(sweep: xr.Dataset) -> list[str]:
    """The sweep axes of a combined dataset: the dimensions of its ``status`` variable."""
    return list(sweep["status"].dims) if "status" in sweep else []


def fix_dims(obj, dims, keep, select: dict | None = None):
    """``obj`` at one label of every sweep dim in ``dims`` not in ``keep``: ``select[dim]`` or the first label.

    Returns the selection and the fixed {dim: label}, which titles must name: a
    figure of a 3-D sweep shows a slice, and a reader has to know which.
    """
    select = dict(select or {})
    fixed = {dim: select.get(dim, obj[dim].values.tolist()[0]) for dim in dims if dim not in keep}
    return obj.sel(fixed), fixed
