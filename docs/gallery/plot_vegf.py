"""
The VEGF field (``vegf``)
=========================

The VEGF concentration c that the cells follow (the paper's Fig 9), with its
profile along x: ``angio-sweep plot DIR --kind vegf`` draws it once per VEGF
profile of a sweep.
"""

from angio_sweep import run_scene
from angio_sweep.plotting import vegf_figure

ds = run_scene("tumour", grid={"shape": [48, 48]}, time={"t_end": 0.5})
print(ds.attrs["vegf_kind"])

fig = vegf_figure(ds)
