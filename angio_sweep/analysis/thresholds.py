"""The thresholds of [explore] folders with the band in which their replicates disagree.

    angio-sweep thresholds DIR [DIR ...]

Per search: the threshold (the midpoint of the final bracket, in the searched scale), the bracket, and the
band in which single replicates disagree: from the largest probed value at which every replicate is on
the low end's side of the level to the smallest at which every replicate is on the high end's side. The
bracket is the bisection's resolution on the mean of the replicates; the band says how far one seed's
threshold can lie from it. A search still running (no ``analysis/explore.nc`` yet) gets its bracket so
far, from the probes' mean metric.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import xarray as xr

from ..sweep.runfile import open_netcdf, open_run
from . import metrics as metric_defs
from .scalars import value_at

EXPLORE_TABLE = Path("analysis") / "explore.nc"


def _value(ds: xr.Dataset, metric: str, t: float) -> float:
    if metric in ds.data_vars:
        return value_at(ds[metric].load(), t)
    return value_at(getattr(metric_defs, metric)(ds["f"]), t)


def _probes(folder: Path, key: list[str], over: list[str] | None, metric: str, t: float) -> dict:
    """{search label: {probed value: [each replicate's metric]}} of the completed runs in ``folder``."""
    per: dict[str, dict[float, list[float]]] = {}
    for path in sorted(folder.glob("*.nc")):
        with open_run(path) as ds:
            if ds.attrs.get("status") != "completed":
                continue
            config = json.loads(ds.attrs["config_json"])
            label = str(config[over[0]][over[1]]) if over else "-"
            per.setdefault(label, {}).setdefault(config[key[0]][key[1]], []).append(_value(ds, metric, t))
    return per


def replicate_band(folder, table: xr.Dataset) -> dict[str, tuple[float, float]]:
    """{search label: (low, high)}: the band of the module docstring for each search of ``table``."""
    over = table.attrs["over_key"].split(".") if table.attrs["over_key"] else None
    per = _probes(Path(folder), table.attrs["key"].split("."), over, table.attrs["metric"], table.attrs["time"])
    level = table.attrs["level"]
    out = {}
    for i, label in enumerate(table["search"].values.tolist()):
        probes = per.get(str(label), {})
        # the side of the low end: below the level if the low end's metric is (the usual case)
        below_low = np.mean(probes[min(probes)]) < level if probes else True
        low_side = [
            v for v, ys in probes.items() if all((y < level) == below_low for y in ys) and v <= table["low"].values[i]
        ]
        high_side = [
            v for v, ys in probes.items() if all((y < level) != below_low for y in ys) and v >= table["high"].values[i]
        ]
        out[str(label)] = (max(low_side, default=np.nan), min(high_side, default=np.nan))
    return out


def bracket_so_far(folder, metric: str, t: float, level: float, key: str, over: str | None) -> dict:
    """{search label: (below, above, {value: mean metric})} of a search still running: the largest probed
    value whose mean is below ``level`` and the smallest at or above it (probes with 2+ replicates done)."""
    per = _probes(Path(folder), key.split("."), over.split(".") if over else None, metric, t)
    out = {}
    for label, probes in per.items():
        means = {v: float(np.mean(ys)) for v, ys in probes.items() if len(ys) > 1}
        below = [v for v, m in means.items() if m < level]
        above = [v for v, m in means.items() if m >= level]
        out[label] = (max(below, default=np.nan), min(above, default=np.nan), means)
    return out


def _search_of(folder: Path):
    """The search (``sweep.explore.Search``) of the folder's experiment, from the text its manifest keeps."""
    import tomllib  # deferred: only for a folder whose search has no table yet

    # deferred, start-up: loads pydantic (importing this module alone does not)
    from ..sweep.experiment import experiment_from_document

    text = json.loads((folder / "sweep.json").read_text())["experiment_text"]
    return experiment_from_document(tomllib.loads(text), folder / "sweep.json", text).explore


def report(folder: Path) -> str:
    if not (folder / EXPLORE_TABLE).is_file():
        s = _search_of(folder)
        lines = []
        so_far = bracket_so_far(folder, s.metric, s.time, s.level, s.key, s.over_key)
        for label, (below, above, means) in so_far.items():
            lines.append(
                f"{folder} (running): {s.over_key or 'search'} = {label}: {len(means)} probes done; bracket so far "
                f"{below:.4g}..{above:.4g}; means " + ", ".join(f"{v:.4g}: {m:.3g}" for v, m in sorted(means.items()))
            )
        return "\n".join(lines)
    with open_netcdf(folder / EXPLORE_TABLE) as table:
        table = table.load()
    bands = replicate_band(folder, table)
    lines = []
    for i, label in enumerate(table["search"].values.tolist()):
        lo, hi = bands[str(label)]
        lines.append(
            f"{folder}: {table.attrs['over_key'] or 'search'} = {label}: {table['outcome'].values[i]}, "
            f"threshold {table['threshold'].values[i]:.4g} (bracket {table['low'].values[i]:.4g}.."
            f"{table['high'].values[i]:.4g}, {int(table['probes'].values[i])} probes x "
            f"{table.attrs['replicates']} seeds); replicates disagree within {lo:.4g}..{hi:.4g}"
        )
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folders", nargs="+", type=Path, metavar="DIR", help="results folders of [explore] files")


def command(args: argparse.Namespace) -> int:
    for folder in args.folders:
        if not (folder / "sweep.json").is_file():
            print(f"error: {folder}: not a results folder (no sweep.json)", file=sys.stderr)
            return 2
        print(report(folder), flush=True)
    return 0
