"""
ODE against PDE model, same seed (``paired``)
=============================================

A sweep over the field model M (0: the ODE model, 1: the Cahn-Hilliard PDE)
compared run by run: the cells of each model and their distance, for the same
seed (the paper's Fig 8). ``angio-sweep plot DIR --kind paired`` draws it for
any sweep with an axis over ``params.M``.
"""

import tempfile
from pathlib import Path

from angio_sweep import run_sweep
from angio_sweep.plotting import plot_folder

folder = Path(tempfile.mkdtemp())
experiment = folder / "paired.toml"
experiment.write_text("""
[experiment]
name = "paired"
scene = "sprouting"

[grid]
shape = [32, 32]

[time]
t_end = 2.0

[[sweep.axes]]
name = "M"
key = "params.M"
values = [0.0, 1.0]
""")
result = run_sweep(experiment, out_dir=folder / "results", mode="serial", quiet=True)
print([o.status for o in result.outcomes])

# %%
# ``plot_folder`` draws the kinds asked into ``DIR/figures/`` and returns the files.
figures = plot_folder(result.folder, kinds=["paired"])
print([p.name for p in figures])
