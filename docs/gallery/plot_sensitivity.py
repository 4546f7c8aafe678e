"""
Sensitivity indices (``sensitivity``)
=====================================

A Morris screening of two parameters: each metric's mean absolute elementary
effect mu* and its spread sigma, per parameter. ``angio-sweep sensitivity DIR``
writes the table (``analysis/sensitivity.nc``) and these charts; ``angio-sweep
plot DIR --kind sensitivity`` redraws them.
"""

import tempfile
from pathlib import Path

from angio_sweep import run_sweep
from angio_sweep.analysis import sensitivity
from angio_sweep.plotting import plot_folder

folder = Path(tempfile.mkdtemp())
experiment = folder / "morris.toml"
experiment.write_text("""
[experiment]
name = "morris"
scene = "tumour"

[grid]
shape = [32, 32]

[time]
t_end = 2.0

[sweep]
design = "morris"
samples = 3                   # trajectories r: r (k + 1) = 3 x 3 = 9 runs
levels = 4

[[sweep.ranges]]
key = "params.mu"
bounds = [1.0, 100.0]
scale = "log"

[[sweep.ranges]]
key = "params.F_rep"          # no bounds: the parameter's sampling range (angio-sweep params)
""")
result = run_sweep(experiment, out_dir=folder / "results", mode="serial", quiet=True)

# %%
# The indices (what ``angio-sweep sensitivity DIR`` computes and prints):
table = sensitivity.analyse(result.folder, metrics=["vessel_area", "mean_x"])
sensitivity.write(table, result.folder)
print(table["mu_star"].to_series())

figures = plot_folder(result.folder, kinds=["sensitivity"])
