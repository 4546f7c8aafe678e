"""
A metric over time (``metric-time``)
====================================

A metric at every saved time, a line per label of a swept axis (the mean over
replicates): ``angio-sweep plot DIR --kind metric-time``.
"""

import tempfile
from pathlib import Path

from angio_sweep import run_sweep
from angio_sweep.plotting import plot_folder

folder = Path(tempfile.mkdtemp())
experiment = folder / "metric-time.toml"
experiment.write_text("""
[experiment]
name = "metric-time"
scene = "tumour"

[grid]
shape = [32, 32]

[time]
t_end = 2.0

[output]
field_interval = 0.25

[[sweep.axes]]
name = "mu"
key = "params.mu"
values = [1.0, 100.0]
""")
result = run_sweep(experiment, out_dir=folder / "results", mode="serial", quiet=True)

figures = plot_folder(result.folder, kinds=["metric-time"], metrics=["vessel_area"])
