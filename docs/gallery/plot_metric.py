"""
A metric against a parameter (``metric``)
=========================================

A scalar metric of each run (here the vessel area; ``--metrics`` names others,
by default vessel_area, vessel_length, branch_points and mean_x) against a
swept parameter, the mean over replicates with its spread, a line per label of
another axis if there is one: ``angio-sweep plot DIR --kind metric``.
"""

import tempfile
from pathlib import Path

from angio_sweep import run_sweep
from angio_sweep.plotting import plot_folder

folder = Path(tempfile.mkdtemp())
experiment = folder / "metric.toml"
experiment.write_text("""
[experiment]
name = "metric"
scene = "tumour"

[grid]
shape = [32, 32]

[time]
t_end = 2.0

[sweep]
replicates = 2                # axis "seed": the mean and spread over seeds

[[sweep.axes]]
name = "mu"
key = "params.mu"
values = [1.0, 10.0, 100.0]
""")
result = run_sweep(experiment, out_dir=folder / "results", mode="serial", quiet=True)

figures = plot_folder(result.folder, kinds=["metric"], metrics=["vessel_area"])
