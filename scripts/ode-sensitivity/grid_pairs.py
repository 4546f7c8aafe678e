"""Grid-to-grid distance of the same cells (same seed) in an ensemble folder, against the trail width.

  PYTHONPATH=. python scripts/ode-sensitivity/grid_pairs.py results/ensemble-copy [--reference 1000]

For every seed completed on a grid and on the reference grid (default: the finest present): the cells'
RMS distance between the two runs at t = 1, 2, 5, 10, 15, 20, 30, and the first time it exceeds the
trail width (vessel area / vessel length, f < 0.5, of the reference run at that time). Then the same
for two different seeds on the reference grid (the decorrelated level).
"""

from __future__ import annotations

import argparse

import numpy as np

from angio_sweep.analysis.metrics import vessel_area, vessel_length
from angio_sweep.plotting.collection import load_collection

TIMES = (1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0)


def rms(a, b):
    return np.sqrt((((a - b) ** 2).sum("axis")).mean("cell"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("folder")
    ap.add_argument("--reference", default=None)
    args = ap.parse_args()
    col = load_collection(args.folder)
    done = {
        (str(col.coords_of(r)["grid"]), int(col.coords_of(r)["seed"])): r
        for r in col.run_ids()
        if col.status(r) == "completed"
    }
    grids = sorted({g for g, _ in done}, key=int)
    ref = args.reference or grids[-1]
    cache = {}

    def run(key):
        if key not in cache:
            ds = col.run(done[key])
            cache[key] = (ds["position"].load(), (vessel_area(ds["f"]) / vessel_length(ds["f"])).load())
        return cache[key]

    print(
        f"reference grid {ref}; completed: "
        + ", ".join(f"{g}: {sorted(s for gg, s in done if gg == g)}" for g in grids)
    )
    for grid in grids:
        if grid == ref:
            continue
        for seed in sorted(s for g, s in done if g == grid and (ref, s) in done):
            (pa, _), (pr, width) = run((grid, seed)), run((ref, seed))
            d = rms(pa, pr)
            w = width.interp(time=d["cell_time"]).values
            over = d["cell_time"].values[(d.values > w) & (d["cell_time"].values >= 0.5)]
            at = " ".join(f"{float(d.sel(cell_time=t, method='nearest')):.3g}" for t in TIMES)
            print(
                f"grid {grid} vs {ref}, seed {seed}: cells RMS at t = {TIMES}: {at}; "
                f"> trail width from t = {over[0] if over.size else np.nan:.1f} "
                f"(width {float(width.sel(time=10)):.2f} at t=10, {float(width.sel(time=30)):.2f} at t=30)"
            )
    seeds = sorted(s for g, s in done if g == ref)
    if len(seeds) > 1:
        d = rms(run((ref, seeds[0]))[0], run((ref, seeds[1]))[0])
        print(
            f"grid {ref}, seed {seeds[0]} vs seed {seeds[1]}: cells RMS "
            + " ".join(f"{float(d.sel(cell_time=t, method='nearest')):.3g}" for t in TIMES)
        )


if __name__ == "__main__":
    main()
