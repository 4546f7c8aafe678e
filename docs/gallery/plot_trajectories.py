"""
Cell trajectories (``trajectories``)
====================================

Each cell's x coordinate over time (the paper's Fig 7): ``angio-sweep plot DIR
--kind trajectories`` draws it, with a CSV of the values beside the figure.
"""

from angio_sweep import run_scene
from angio_sweep.plotting import x_trajectories

# Cells are saved more often than fields (output.cell_interval).
ds = run_scene("tumour", grid={"shape": [48, 48]}, time={"t_end": 3.0}, output={"cell_interval": 0.1})

fig = x_trajectories(ds)
