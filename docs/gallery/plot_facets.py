"""
A grid of runs (``facets``)
===========================

f at one time for every run of a sweep, a row per label of one axis and a
column per label of another (default: mu across, M down; ``--rows``,
``--cols`` choose): ``angio-sweep plot DIR --kind facets``. A CSV beside each
figure names the run shown in each panel.
"""

import tempfile
from pathlib import Path

from angio_sweep import run_sweep
from angio_sweep.plotting import plot_folder

folder = Path(tempfile.mkdtemp())
experiment = folder / "facets.toml"
experiment.write_text("""
[experiment]
name = "facets"
scene = "tumour"

[grid]
shape = [32, 32]

[time]
t_end = 2.0

[[sweep.axes]]
name = "mu"
key = "params.mu"
values = [1.0, 100.0]

[[sweep.axes]]
name = "M"
key = "params.M"
values = [0.0, 1.0]
""")
result = run_sweep(experiment, out_dir=folder / "results", mode="serial", quiet=True)

figures = plot_folder(result.folder, kinds=["facets"], rows="M", cols="mu")
