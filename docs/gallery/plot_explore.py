"""
A threshold search (``explore``)
================================

An ``[explore]`` section bisects a setting for the value at which a metric
crosses a level, here the degradation rate mu at which the cells' mean x
reaches 2.6 at t = 2. ``angio-sweep run`` writes the probes and the
thresholds to ``analysis/explore.nc``; ``angio-sweep plot DIR --kind explore``
draws every probe and the threshold found.
"""

import tempfile
from pathlib import Path

import xarray as xr

from angio_sweep.cli.main import main as angio_sweep
from angio_sweep.plotting import plot_folder

folder = Path(tempfile.mkdtemp())
experiment = folder / "explore.toml"
experiment.write_text("""
[experiment]
name = "explore"
scene = "tumour"

[grid]
shape = [32, 32]

[time]
t_end = 2.0

[explore]
metric = "mean_x"             # a scalar metric or a per-snapshot run variable
level = 2.6                   # the level it crosses
key = "params.mu"             # the setting searched
bracket = [1.0, 100.0]        # the metric lies on either side of the level at the ends
scale = "log"                 # bisect log10(mu)
tol = 0.5                     # stop when the bracket is this narrow (in log10 mu)
max_probes = 6
""")
# The searches run through the command (the Python API runs sweeps, not searches):
out = folder / "results"
angio_sweep(["run", str(experiment), "--out", str(out), "--serial", "--quiet"])
with xr.open_dataset(out / "analysis" / "explore.nc") as found:
    print(found[["threshold", "low", "high", "probes"]])

figures = plot_folder(out, kinds=["explore"])
