"""An animation of f with the cells of one run: mp4 through ffmpeg (the imageio-ffmpeg package ships one), GIF
(Pillow) if there is none."""

from __future__ import annotations

import shutil
from pathlib import Path

import matplotlib
import numpy as np
import xarray as xr
from matplotlib.animation import FFMpegWriter, PillowWriter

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
MIN_SECONDS, MAX_SECONDS = 4.0, 20.0  # how long a movie lasts (at most 24 frames/s, at least 1)


def ffmpeg_path() -> str | None:
    """An ffmpeg binary: imageio-ffmpeg's (a dependency), else one on the PATH, else None."""
    try:
        # deferred, start-up: the ffmpeg binary's package, for mp4 animations only
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):  # not installed, or no binary for this platform
        return shutil.which("ffmpeg")


def animation_suffix() -> str:
    """'.mp4' when there is an ffmpeg (``ffmpeg_path``), else '.gif' (matplotlib depends on Pillow)."""
    return ".mp4" if ffmpeg_path() else ".gif"


def movie_fps(n_frames: int) -> int:
    """Frames per second that make ``n_frames`` last MIN_SECONDS to MAX_SECONDS (1 to 24 frames a second)."""
    fps = int(np.clip(np.ceil(n_frames / MAX_SECONDS), 1, 24))
    return max(1, min(fps, int(n_frames // MIN_SECONDS)))


def frame_times(ds: xr.Dataset) -> np.ndarray:
    """The times of the frames: every cell snapshot (the cells move smoothly), or every field snapshot if
    there are as many of those."""
    field, cells = ds["time"].values, ds["cell_time"].values
    return cells if cells.size > field.size else field


def _trails(ds: xr.Dataset, t: float):
    """Each cell's positions over (t - TRAIL, t]: (cell_time, cell, axis) values."""
    return ds["position"].sel(cell_time=slice(t - TRAIL, t)).transpose("cell_time", "cell", "axis").values


def animate_run(ds: xr.Dataset, path, fps: int | None = None, dpi: int = 120) -> Path:
    """Write f and the cells over the run to ``path`` (suffix replaced by the writer's); return it.

    One frame per cell snapshot (``frame_times``), f the latest field snapshot
    at or before it (the title says which), the cells with their last ``TRAIL``
    time units of path, on the fixed scale [0, 1]; ``fps`` by default ``movie_fps``.
    """
    path = Path(path).with_suffix(animation_suffix())
    times = frame_times(ds)
    fps = fps or movie_fps(len(times))
    fig = new_figure(PANEL_WIDTH + 2.2, PANEL_WIDTH + 1.2)
    ax = fig.subplots()
    field_times = ds["time"].values
    image = draw_field(ax, ds["f"].isel(time=0))
    colorbar(fig, image, ax, F_LABEL)
    cells = draw_cells(ax, cells_at(ds, times[0])[0])
    trails = [ax.plot([], [], color=CELL_STYLE["c"], linewidth=0.8, alpha=0.8)[0] for _ in range(ds.sizes["cell"])]
    fig.suptitle(wrap(run_title(ds, "f and cells"), 75), fontsize=9)

    def frame(i: int):
        t = float(times[i])
        j = max(int(np.searchsorted(field_times, t + 1e-9 * max(1.0, abs(t)), side="right")) - 1, 0)
        image.set_data(ds["f"].isel(time=j).transpose("y", "x").values)
        positions, t_cells = cells_at(ds, t)
        cells.set_offsets(positions[:, :2])
        path_xy = _trails(ds, t_cells)
        for k, line in enumerate(trails):
            line.set_data(path_xy[:, k, 0], path_xy[:, k, 1])
        t_field = float(field_times[j])
        ax.set_title(f"t = {t:g}" + (f" (f at t = {t_field:g})" if abs(t_field - t) > 1e-9 * max(1.0, t) else ""))

    fig.set_dpi(dpi)
    frame(0)
    fig.draw_without_rendering()  # the constrained layout, once: the frames share it
    fig.set_layout_engine(None)  # else every saved frame lays the figure out again in a draw of its own
    if path.suffix == ".mp4":
        writer = FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])  # plays everywhere
        with matplotlib.rc_context({"animation.ffmpeg_path": ffmpeg_path()}):
            _write_frames(fig, writer, path, dpi, frame, len(times))
    else:
        _write_frames(fig, PillowWriter(fps=fps), path, dpi, frame, len(times))
    return path


def _write_frames(fig, writer, path: Path, dpi: int, frame, n_frames: int) -> None:
    """Each frame drawn once, by the writer's grab (``FuncAnimation.save`` draws it once more before)."""
    with writer.saving(fig, path, dpi):
        for i in range(n_frames):
            frame(i)
            writer.grab_frame()
