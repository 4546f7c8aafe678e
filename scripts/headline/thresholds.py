"""The thresholds of [explore] folders with the replicates' band (issue 12's headline table).

    python scripts/headline/thresholds.py results/explore-tumour-mu-128 results/explore-tumour-mu-64 ...

Per search: the threshold (midpoint of the final bracket, in the searched scale), the bracket, and the band in
which the replicates disagree: from the largest probed value at which every replicate is on the low end's side
to the smallest at which every replicate is on the high end's side. The bracket is the bisection's resolution on
the mean of the replicates; the band says how far a single seed's threshold can lie from it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import xarray as xr

from angio_sweep.analysis import metrics as metric_defs
from angio_sweep.analysis.scalars import value_at


def _value(ds: xr.Dataset, metric: str, t: float) -> float:
    if metric in ds.data_vars:
        return value_at(ds[metric].load(), t)
    return value_at(getattr(metric_defs, metric)(ds["f"]), t)


def band(folder: Path, table: xr.Dataset) -> dict[str, tuple[float, float]]:
    key = table.attrs["key"].split(".")
    over = table.attrs["over_key"].split(".") if table.attrs["over_key"] else None
    per: dict[str, dict[float, list[float]]] = {}
    for path in sorted(folder.glob("*.nc")):
        with xr.open_dataset(path) as ds:
            if ds.attrs.get("status") != "completed":
                continue
            config = json.loads(ds.attrs["config_json"])
            value = config[key[0]][key[1]]
            label = str(config[over[0]][over[1]]) if over else "-"
            per.setdefault(label, {}).setdefault(value, []).append(
                _value(ds, table.attrs["metric"], table.attrs["time"])
            )
    out = {}
    level = table.attrs["level"]
    for i, label in enumerate(table["search"].values.tolist()):
        probes = per.get(label, {})
        lo_end = table["low"].values[i]
        # the side of the low end: below the level if the low end's metric is (the usual case here)
        below_low = np.mean(probes.get(min(probes), [np.nan])) < level if probes else True
        low_side = [v for v, ys in probes.items() if all((y < level) == below_low for y in ys) and v <= lo_end]
        high_side = [
            v for v, ys in probes.items() if all((y < level) != below_low for y in ys) and v >= table["high"].values[i]
        ]
        out[label] = (max(low_side, default=np.nan), min(high_side, default=np.nan))
    return out


def probes_so_far(folder: Path, metric="vessel_area", t=30.0, level=1.0, key="mu", over="M") -> None:
    """A search still running (no explore.nc yet): the bracket so far, from the probes' mean metric."""
    per: dict = {}
    for path in sorted(folder.glob("*.nc")):
        with xr.open_dataset(path) as ds:
            if ds.attrs.get("status") != "completed":
                continue
            p = json.loads(ds.attrs["config_json"])["params"]
            per.setdefault(p[over], {}).setdefault(p[key], []).append(_value(ds, metric, t))
    for label, probes in per.items():
        means = {v: float(np.mean(ys)) for v, ys in probes.items() if len(ys) > 1}
        below = [v for v, m in means.items() if m < level]
        above = [v for v, m in means.items() if m >= level]
        print(
            f"{folder} (running): {over} = {label}: {len(means)} probes done; bracket so far "
            f"{max(below, default=np.nan):.4g}..{min(above, default=np.nan):.4g}; means "
            + ", ".join(f"{v:.4g}: {m:.3g}" for v, m in sorted(means.items()))
        )


def main(argv) -> int:
    for folder in map(Path, argv):
        if not (folder / "analysis" / "explore.nc").is_file():
            probes_so_far(folder)
            continue
        table = xr.open_dataset(folder / "analysis" / "explore.nc").load()
        bands = band(folder, table)
        for i, label in enumerate(table["search"].values.tolist()):
            lo, hi = bands[label]
            print(
                f"{folder}: {table.attrs['over_key'] or 'search'} = {label}: {table['outcome'].values[i]}, "
                f"threshold {table['threshold'].values[i]:.4g} (bracket {table['low'].values[i]:.4g}.."
                f"{table['high'].values[i]:.4g}, {int(table['probes'].values[i])} probes x "
                f"{table.attrs['replicates']} seeds); replicates disagree within {lo:.4g}..{hi:.4g}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
