"""The first sweep's vessel area, mean over the replicates (run the sweep first)."""

from angio_sweep import open_sweep
from angio_sweep.analysis.metrics import vessel_area

sweep = open_sweep("results/first-sweep")  # dims mu, M, vegf, seed, time, y, x, cell_time, cell, axis
print(sweep.status.to_series().value_counts())  # completed / failed / missing

area = vessel_area(sweep.f)  # f < 0.5, in length unit^2, over mu, M, vegf, seed and time
last = area.isel(time=-1)
mean, spread = last.mean("seed"), last.std("seed")
print(mean.sel(vegf="tumour").to_pandas())  # rows mu, columns M

# a paired comparison: the same cells and noise at M = 0 and M = 1
difference = last.sel(M=1.0) - last.sel(M=0.0)
print(difference.sel(vegf="tumour").to_pandas())
