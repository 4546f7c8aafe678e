"""
One column per mu (``mu-comparison``)
=====================================

f with the cells' paths, a column per degradation rate mu (the paper's Figs
11-13): ``angio-sweep plot DIR --kind mu-comparison``, for a sweep with an
axis over ``params.mu``.
"""

import tempfile
from pathlib import Path

from angio_sweep import run_sweep
from angio_sweep.plotting import plot_folder

folder = Path(tempfile.mkdtemp())
experiment = folder / "mu.toml"
experiment.write_text("""
[experiment]
name = "mu"
scene = "tumour"

[grid]
shape = [32, 32]

[time]
t_end = 2.0

[[sweep.axes]]
name = "mu"
key = "params.mu"
values = [1.0, 10.0, 100.0]
""")
result = run_sweep(experiment, out_dir=folder / "results", mode="serial", quiet=True)

figures = plot_folder(result.folder, kinds=["mu-comparison"])
