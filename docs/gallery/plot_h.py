"""
The cells' kernel field H (``H``)
=================================

H, the sum of the cells' kernels through which the cells degrade f (the
paper's eq. 2.6), at a few saved times: ``angio-sweep plot DIR --kind H``.
"""

from angio_sweep import run_scene
from angio_sweep.plotting import h_snapshots

ds = run_scene("tumour", grid={"shape": [48, 48]}, time={"t_end": 2.0}, output={"field_interval": 0.5})

fig = h_snapshots(ds, times=[0.0, 2.0])
