"""
The cells' kernel field H (``H``)
=================================

``H = sum_i exp(-|x - x_i| / a5)``, the cells' kernel field (f changes only
where H > 0), at a few saved times, as in the paper's Figs 2 and 4:
``angio-sweep plot DIR --kind H``.
"""

from angio_sweep import run_scene
from angio_sweep.plotting import h_snapshots

ds = run_scene("tumour", grid={"shape": [48, 48]}, time={"t_end": 2.0}, output={"field_interval": 0.5})

fig = h_snapshots(ds, times=[0.0, 2.0])
