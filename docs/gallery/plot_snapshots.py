"""
Field snapshots (``snapshots``)
===============================

The fibronectin density f at a few saved times, with the cells on top (the
paper's Figs 1, 3, 5, 6 and 10): the figure ``angio-sweep plot DIR --kind
snapshots`` draws for each run.
"""

from angio_sweep import run_scene
from angio_sweep.plotting import field_snapshots

# The tumour scene on a 48 x 48 grid to t = 2, a field snapshot every 0.5.
ds = run_scene("tumour", grid={"shape": [48, 48]}, time={"t_end": 2.0}, output={"field_interval": 0.5})
print(ds.attrs["status"], dict(ds.sizes))

# %%
# ``field_snapshots`` returns a matplotlib figure; ``times`` picks the panels
# (default: four saved times spread over the run).
fig = field_snapshots(ds, times=[0.0, 1.0, 2.0])
