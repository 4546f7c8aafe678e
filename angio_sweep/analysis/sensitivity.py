"""Sensitivity indices of a finished sampling design: Morris mu*/sigma, Sobol S1/ST, with confidence intervals.

The folder's manifest keeps the design (``sweep.designs``: the SALib problem
and its sampled rows), so the indices need nothing but the folder. The
estimators are SALib's (``SALib.analyze.morris`` and ``.sobol``, bootstrap
confidence intervals at ``conf_level``), applied to one scalar per run and
time: a metric of ``analysis.metrics`` (vessel area, length, branch points,
front, mean x, spread, distance to the source) or a per-snapshot variable of
the run files (``mass``, ``energy``, ``f_min``...). The result is a labelled
dataset over (metric, time, parameter), written to ``analysis/sensitivity.nc``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..sweep.designs import SAMPLE_DIM
from ..sweep.folder import analysis_path, read_manifest
from ..sweep.runfile import open_run, run_path, write_run
from . import metrics as metric_defs
from .scalars import check_names, value_at

DEFAULT_METRICS = (
    "vessel_area",
    "vessel_length",
    "branch_points",
    "leading_x",
    "mean_x",
    "radius_of_gyration",
    "mean_distance_to_point",
)
TABLE_NAME = "sensitivity.nc"
INDEX_TEXT = {
    "mu_star": "Morris mu*: mean absolute elementary effect",
    "mu_star_conf": "bootstrap half-width of mu*",
    "sigma": "Morris sigma: spread of the elementary effects (interactions, non-linearity)",
    "morris_mu": "Morris mu: mean elementary effect (signed)",
    "S1": "Sobol first-order index",
    "S1_conf": "bootstrap half-width of S1",
    "ST": "Sobol total-order index",
    "ST_conf": "bootstrap half-width of ST",
}


def _design(manifest: dict, folder) -> dict:
    design = manifest.get("design")
    if not design:
        raise ValueError(f'{folder}: not a sampling design (sweep.design = "morris" or "sobol")')
    if design["kind"] not in ("morris", "sobol"):
        raise ValueError(
            f"{folder}: design '{design['kind']}' has no sensitivity estimator here (Latin hypercube "
            f'samples explore; indices need design = "morris" or "sobol")'
        )
    return design


def sample_values(folder, names, times, threshold: float = 0.5, selections=()) -> xr.DataArray:
    """One value per (metric, time, sample): NaN where the run failed or is missing.

    ``selections``: (dim, label) pairs (``--sel cell=0 --sel axis=x``) taking one label of a run
    variable's own dims besides time (``position`` is over cell_time, cell and axis), so that it is one
    number per snapshot (``_selected``)."""

    folder = Path(folder)
    manifest = read_manifest(folder)
    ids = [run["run_id"] for run in sorted(manifest["runs"], key=lambda r: r["index"])]
    out = np.full((len(names), len(times), len(ids)), np.nan)
    cache, late = None, {}
    for s, rid in enumerate(ids):
        path = run_path(folder, rid)
        if not path.is_file():
            continue
        with open_run(path) as ds:
            if ds.attrs.get("status") != "completed":
                continue
            check_names(names, ds.data_vars)
            _check_selections(selections, [ds[n] for n in names if n in ds.data_vars])
            for m, name in enumerate(names):
                if name in ds.data_vars:
                    da = _selected(ds[name], selections).load()
                else:
                    if cache is None:
                        cache = metric_defs.cached_metrics(folder, threshold)
                    if rid in cache.indexes["run"]:
                        da = cache[name].sel(run=rid)
                    else:  # written after the cache was (a design still running): this run's own metrics
                        if rid not in late:
                            late[rid] = metric_defs.compute_metrics(ds.load(), threshold)
                        da = late[rid][name]
                for k, t in enumerate(times):
                    out[m, k, s] = value_at(da, t)
    return xr.DataArray(
        out,
        dims=("metric", "time", "sample"),
        coords={"metric": list(names), "time": np.asarray(times, float), "sample": np.arange(len(ids))},
    )


_TIME_DIMS = ("time", "cell_time")


def _check_selections(selections, variables) -> None:
    """ValueError for a --sel of the design's own ``sample``, or of a dim that none of ``variables`` has."""
    for dim, label in selections:
        if dim == SAMPLE_DIM:
            raise ValueError(
                f"--sel {dim}={label}: the indices need every sample of the design; --sel selects along a run "
                f"variable's own dims (e.g. --sel cell=0 --sel axis=x for position)"
            )
        if not any(dim in v.dims and dim not in _TIME_DIMS for v in variables):
            own = sorted({d for v in variables for d in v.dims if d not in _TIME_DIMS})
            raise ValueError(
                f"--sel {dim}={label}: no metric has a dim '{dim}'; "
                + (f"their dims besides time: {', '.join(own)}" if own else "the metrics have no dims besides time")
            )


def _selected(da: xr.DataArray, selections) -> xr.DataArray:
    """``da`` at the --sel labels of its dims besides time; ValueError for a dim left unselected (how to
    select it, with its labels)."""
    from .selection import left_dims_text, resolve

    own = [d for d in da.dims if d not in _TIME_DIMS]
    coords = {d: da[d].values for d in own}
    chosen = resolve([(d, label) for d, label in selections if d in own], coords)
    left = [d for d in own if d not in chosen]
    if left:
        raise ValueError(
            f"--metric {da.name}: has the dim{'s' * (len(left) > 1)} {', '.join(left)} besides time; select one "
            f"label of each, e.g. {left_dims_text(left, coords)}"
        )
    return da.isel({d: list(coords[d].tolist()).index(v) for d, v in chosen.items()})


def indices(
    design: dict, y: np.ndarray, *, conf_level: float = 0.95, num_resamples: int = 1000, seed: int = 0
) -> dict[str, np.ndarray]:
    """SALib's indices of one output ``y`` (one value per sample, in design order)."""
    from SALib.analyze import morris, sobol  # deferred: SALib imports pandas and matplotlib

    problem = design["problem"]
    if design["kind"] == "morris":
        rows = np.asarray(design["rows"], float)
        si = morris.analyze(
            problem, rows, y, num_levels=design["levels"], conf_level=conf_level, num_resamples=num_resamples, seed=seed
        )
        # SALib's "mu" is named morris_mu: a design's parameter (a coordinate of the sweep) may be called mu
        return {
            ("morris_mu" if k == "mu" else k): np.asarray(si[k], float)
            for k in ("mu_star", "mu_star_conf", "sigma", "mu")
        }
    # SALib's Sobol estimator seeds its resampling only with a truthy seed: seed 0 would draw from numpy's global
    # generator (other intervals at every call). A Generator is truthy, and draws as the integer seed does.
    si = sobol.analyze(
        problem,
        y,
        calc_second_order=False,
        conf_level=conf_level,
        num_resamples=num_resamples,
        seed=np.random.default_rng(seed),
    )
    return {k: np.asarray(si[k], float) for k in ("S1", "S1_conf", "ST", "ST_conf")}


def complete_trajectories(design: dict, y: np.ndarray) -> np.ndarray:
    """Indices of the Morris trajectories (k + 1 consecutive samples each) whose every sample has a value."""
    k = design["problem"]["num_vars"]
    ok = np.isfinite(np.asarray(y, float)).reshape(-1, k + 1).all(axis=1)
    return np.flatnonzero(ok)


def _partial_morris(design: dict, y: np.ndarray) -> tuple[dict, np.ndarray]:
    """The design and output restricted to the complete trajectories: itself a Morris design with fewer of them."""
    keep = complete_trajectories(design, y)
    k1 = design["problem"]["num_vars"] + 1
    samples = (keep[:, None] * k1 + np.arange(k1)).ravel()
    rows = np.asarray(design["rows"], float)[samples]
    return {**design, "rows": rows.tolist(), "samples": len(keep)}, np.asarray(y, float)[samples]


MIN_RESAMPLES = 2  # a bootstrap interval is the spread of the resampled indices: it needs two at least


def resamples_problem(n) -> str | None:
    """Why ``n`` is no count of bootstrap resamples, or None."""
    if type(n) is not int or n < MIN_RESAMPLES:
        return (
            f"--resamples (num_resamples): expected an integer >= {MIN_RESAMPLES} (bootstrap resamples of "
            f"the confidence intervals; default 1000), got {n!r}"
        )
    return None


def analyse(
    folder,
    metrics=DEFAULT_METRICS,
    times=None,
    *,
    threshold: float = 0.5,
    conf_level: float = 0.95,
    num_resamples: int = 1000,
    seed: int = 0,
    partial: bool = False,
    selections=(),
) -> xr.Dataset:
    """The indices of every metric at every time (default: the last saved time) over the design's parameters.

    A metric with a failed or missing run is left NaN for that time (the
    estimators need every sample); ``n_failed`` says how many runs were missing.
    ``partial`` (Morris only): use the trajectories whose runs all have a value
    (a design still running, or one with failed runs); each is an elementary-effect
    path of its own, so the complete ones are a Morris design with fewer
    trajectories (``n_trajectories``; at least 2 are needed). ``selections``: (dim, label) pairs
    taking one label of a run variable's dims besides time (``sample_values``).
    """
    if problem := resamples_problem(num_resamples):  # before anything is read: SALib divides by it
        raise ValueError(problem)
    folder = Path(folder)
    manifest = read_manifest(folder)
    design = _design(manifest, folder)
    if times is None:
        first = next(r for r in manifest["runs"] if run_path(folder, r["run_id"]).is_file())
        with open_run(run_path(folder, first["run_id"])) as ds:
            times = [float(ds["time"].values[-1])]
    values = sample_values(folder, list(metrics), list(times), threshold, selections)
    names = design["problem"]["names"]
    kinds = (
        ("mu_star", "mu_star_conf", "sigma", "morris_mu")
        if design["kind"] == "morris"
        else ("S1", "S1_conf", "ST", "ST_conf")
    )
    if partial and design["kind"] != "morris":
        raise ValueError(f"{folder}: partial analysis is for Morris designs (Sobol's estimators need every sample)")
    data = {k: np.full((len(metrics), len(times), len(names)), np.nan) for k in kinds}
    n_failed = np.zeros((len(metrics), len(times)), int)
    n_traj = np.zeros((len(metrics), len(times)), int)
    for m in range(len(metrics)):
        for k in range(len(times)):
            y = values.values[m, k]
            n_failed[m, k] = int(np.count_nonzero(~np.isfinite(y)))
            used = design
            if n_failed[m, k] and partial:
                used, y = _partial_morris(design, y)
                if used["samples"] < 2:
                    continue
            elif n_failed[m, k]:
                continue
            n_traj[m, k] = used["samples"] if design["kind"] == "morris" else 0
            for name, v in indices(used, y, conf_level=conf_level, num_resamples=num_resamples, seed=seed).items():
                data[name][m, k] = v
    coords = {
        "metric": ("metric", list(metrics), {"long_name": "metric"}),
        "time": (
            "time",
            np.asarray(times, float),
            {"long_name": "time of the metric (time units)", "units": "1", "model_units": "time unit"},
        ),
        "parameter": ("parameter", names, {"long_name": "parameter varied by the design"}),
    }
    ds = xr.Dataset(
        {k: (("metric", "time", "parameter"), v, {"long_name": INDEX_TEXT[k]}) for k, v in data.items()}, coords=coords
    )
    ds["n_failed"] = (("metric", "time"), n_failed, {"long_name": "samples without a value (failed or missing runs)"})
    if design["kind"] == "morris":
        ds["n_trajectories"] = (
            ("metric", "time"),
            n_traj,
            {"long_name": f"Morris trajectories the indices use (of {design['samples']})"},
        )
    ds["value"] = values.assign_attrs(long_name="the metric per sample")
    if "sample" in ds.coords:
        ds["sample"].attrs.setdefault("long_name", "sample of the design")
    ds.attrs.update(
        {
            "design": design["kind"],
            "samples": design["samples"],
            "conf_level": conf_level,
            "num_resamples": num_resamples,
            "experiment": manifest["experiment"],
            "bounds": str(dict(zip(names, design["problem"]["bounds"]))),
            "scales": " ".join(r["scale"] for r in design["ranges"]),
            "selection": " ".join(f"{d}={label}" for d, label in selections),  # --sel: the variables' labels
        }
    )
    return ds


def upgrade(ds: xr.Dataset) -> xr.Dataset:
    """A table written before the Morris mean was named ``morris_mu`` (it was ``mu``), as written now."""
    if "mu" in ds.data_vars and "morris_mu" not in ds.data_vars:
        ds = ds.rename_vars({"mu": "morris_mu"})
    return ds


def write(ds: xr.Dataset, folder) -> Path:
    """``analysis/sensitivity.nc`` in the folder, atomically, with the digest of the runs it derives from
    (``sweep.derived``: ``plot`` refuses a table the runs no longer match)."""
    from ..sweep.derived import stamp

    return write_run(stamp(ds, folder), analysis_path(folder, TABLE_NAME))
