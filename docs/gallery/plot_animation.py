"""
A movie of a run (``animation``)
================================

f and the cells over the whole run, as an mp4 (a GIF where no ffmpeg is
found): ``angio-sweep plot DIR --kind animation``. Here four of its frames,
read back from the movie file.
"""

import tempfile
from pathlib import Path

import imageio_ffmpeg
import numpy as np
from matplotlib.figure import Figure

from angio_sweep import run_scene
from angio_sweep.plotting import animate_run

ds = run_scene(
    "tumour", grid={"shape": [48, 48]}, time={"t_end": 0.6}, output={"cell_interval": 0.1, "field_interval": 0.2}
)
movie = animate_run(ds, Path(tempfile.mkdtemp()) / "tumour", dpi=60)  # the suffix is the writer's
print(movie.name, f"{movie.stat().st_size / 1e3:.0f} kB")

# %%
# Four frames of the movie, spread over the run (imageio-ffmpeg, a dependency,
# reads it back as RGB frames).
reader = imageio_ffmpeg.read_frames(str(movie))
width, height = next(reader)["size"]
frames = [np.frombuffer(frame, np.uint8).reshape(height, width, 3) for frame in reader]
fig = Figure(figsize=(8, 7.5), layout="constrained")
picks = np.linspace(0, len(frames) - 1, 4).astype(int)
for ax, k in zip(fig.subplots(2, 2).ravel(), picks):
    ax.imshow(frames[k])
    ax.set_title(f"frame {k + 1} of {len(frames)}", fontsize=9)
    ax.axis("off")
