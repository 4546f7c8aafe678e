"""An animation of f with the cells of one run: mp4 through ffmpeg when it is installed, GIF (Pillow) otherwise."""

from __future__ import annotations

import shutil
from pathlib import Path

import xarray as xr
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

from ._common import (
    CELL_STYLE,
    F_LABEL,
    PANEL_WIDTH,
    cells_at,
    colorbar,
    draw_cells,
    draw_field,
    new_figure,
    run_title,
    wrap,
)

TRAIL = 2.0  # time units of path drawn behind each cell: shows where it is heading


def animation_suffix() -> str:
    """'.mp4' when ffmpeg is on the PATH, else '.gif' (matplotlib depends on Pillow, so GIF always works)."""
    return ".mp4" if shutil.which("ffmpeg") else ".gif"


def _trails(ds: xr.Dataset, t: float):
    """Each cell's positions over (t - TRAIL, t]: (cell_time, cell, axis) values."""
    return ds["position"].sel(cell_time=slice(t - TRAIL, t)).transpose("cell_time", "cell", "axis").values


def animate_run(ds: xr.Dataset, path, fps: int = 6, dpi: int = 120) -> Path:
    """Write f and the cells at every saved field time to ``path`` (suffix replaced by the writer's); return it.

    One frame per field snapshot, the cells at the nearest cell_time with their
    last ``TRAIL`` time units of path, on the fixed scale [0, 1].
    """
    path = Path(path).with_suffix(animation_suffix())
    fig = new_figure(PANEL_WIDTH + 2.2, PANEL_WIDTH + 1.2)
    ax = fig.subplots()
    times = ds["time"].values
    image = draw_field(ax, ds["f"].isel(time=0))
    colorbar(fig, image, ax, F_LABEL)
    cells = draw_cells(ax, cells_at(ds, times[0])[0])
    trails = [ax.plot([], [], color=CELL_STYLE["c"], linewidth=0.8, alpha=0.8)[0] for _ in range(ds.sizes["cell"])]
    fig.suptitle(wrap(run_title(ds, "f and cells"), 75), fontsize=9)

    def frame(i: int):
        t = float(times[i])
        image.set_data(ds["f"].isel(time=i).transpose("y", "x").values)
        positions, t_cells = cells_at(ds, t)
        cells.set_offsets(positions[:, :2])
        path_xy = _trails(ds, t_cells)
        for k, line in enumerate(trails):
            line.set_data(path_xy[:, k, 0], path_xy[:, k, 1])
        ax.set_title(f"t = {t:g}")
        return [image, cells, *trails]

    movie = FuncAnimation(fig, frame, frames=len(times), blit=False)
    writer = FFMpegWriter(fps=fps) if path.suffix == ".mp4" else PillowWriter(fps=fps)
    movie.save(path, writer=writer, dpi=dpi)
    return path
