"""The figure kinds of ``plot_folder``: per run (drawn from one run) and per sweep (from the job's collection)."""

from __future__ import annotations

import itertools
from collections.abc import Callable

import xarray as xr

from ..sweep.derived import read_table, stale_problem
from ..sweep.folder import analysis_path
from ..sweep.folder_errors import CorruptFileError
from ._common import fix_dims, is_saved
from .animation import animate_run
from .cells import paired_difference, paired_values, trajectory_table, x_trajectories
from .explore import explore_figure
from .facets import default_facets, facet_snapshots
from .fields import field_snapshots, h_snapshots, vegf_figure
from .job import NotApplicable, PlotJob, _safe, _short
from .metric_plots import metric_over_time, metric_over_time_values, metric_vs_parameter, metric_vs_parameter_values
from .paper import F_TIME, fields_with_trajectories
from .sensitivity import chart_sensitivity


def _snapshots(job: PlotJob, ds: xr.Dataset, slug: str) -> None:
    job.save(field_snapshots(ds, job.times), f"snapshots_{slug}")


def _h(job: PlotJob, ds: xr.Dataset, slug: str) -> None:
    job.save(h_snapshots(ds, job.times), f"H_{slug}")


def _trajectories(job: PlotJob, ds: xr.Dataset, slug: str) -> None:
    job.save(x_trajectories(ds), f"trajectories_{slug}", trajectory_table(ds))


def _vegf(job: PlotJob, ds: xr.Dataset, slug: str) -> None:
    if ds.attrs.get("vegf_kind") == "none" or ("c" in ds and float(abs(ds["c"]).max()) == 0.0):
        job.skipped.append(f"vegf of {slug}: no VEGF in this run (c = 0 everywhere)")
        return
    profile = tuple(sorted((k, str(v)) for k, v in ds.attrs.items() if k.startswith("vegf_"))) + (
        tuple(ds.sizes.items()),
    )
    if profile in job.vegf_drawn:  # Fig 9 once per profile, not once per run of a mu sweep
        job.skipped.append(f"vegf of {slug}: the same VEGF as vegf_{job.vegf_drawn[profile]}")
        return
    job.vegf_drawn[profile] = slug
    job.save(vegf_figure(ds), f"vegf_{slug}")


def _animation(job: PlotJob, ds: xr.Dataset, slug: str) -> None:
    job.written.append(animate_run(ds, job.out / f"animation_{slug}"))


def _completed_run(job: PlotJob, coords: dict) -> xr.Dataset:
    rid = job.collection.run_at(coords)
    status = str(job.collection.points["status"].sel(coords).values.item())
    if status != "completed":
        where = ", ".join(f"{k} = {_short(v)}" for k, v in coords.items())
        raise NotApplicable(f"the run at {where} is {status or 'missing'}")
    return job.collection.run(rid)


def _others(job: PlotJob, keep: str) -> dict:
    """Every sweep dim but ``keep`` at its first label."""
    points = job.collection.points
    return {d: points[d].values.tolist()[0] for d in job.collection.dims if d != keep}


def _dim_of(job: PlotJob, key: str, what: str) -> str:
    """The sweep dim whose axis sets ``key`` (any name: the figure follows the key), with two labels or more."""
    dim = job.collection.key_dim(key)
    if dim is None or job.collection.points.sizes[dim] < 2:
        raise NotApplicable(f"needs a sweep axis over {key} with two or more values ({what})")
    return dim


def _paired(job: PlotJob) -> None:
    """Fig 8 from the two smallest M labels (the ODE model is M = 0) at the first label of the other dims."""
    dim = _dim_of(job, "params.M", "e.g. experiments/fig-5-8-sprouting.toml")
    points = job.collection.points
    a, b = sorted(points[dim].values.tolist())[:2]
    others = _others(job, dim)
    ds_a, ds_b = _completed_run(job, {**others, dim: a}), _completed_run(job, {**others, dim: b})
    names = ("ODE", "PDE") if a == 0 else ("a", "b")
    name = f"paired_{dim}" + "-".join(f"{m:g}" for m in (a, b)) + "".join(f"_{k}{_short(v)}" for k, v in others.items())
    job.save(paired_difference(ds_a, ds_b, names), _safe(name), paired_values(ds_a, ds_b))


def _mu_comparison(job: PlotJob) -> None:
    """Figs 11-13: a column per mu label that has a run file, the other dims at their first label."""
    dim = _dim_of(job, "params.mu", "Figs 11-13")
    points = job.collection.points
    others = _others(job, dim)
    ids = [job.collection.run_at({**others, dim: mu}) for mu in points[dim].values.tolist()]
    runs = [job.collection.run(rid) for rid in ids if rid in job.collection.paths]
    if not runs:
        raise NotApplicable("no run file for any mu label")
    # default: the paper's t = 30 when every run saved it, else each run's last snapshot
    time = (
        job.time
        if job.time is not None
        else (F_TIME if all(is_saved(ds["time"].values, F_TIME) for ds in runs) else None)
    )
    name = "mu-comparison" + "".join(f"_{k}{_short(v)}" for k, v in others.items())
    job.save(fields_with_trajectories(runs, time=time), _safe(name))


def _facets(job: PlotJob) -> None:
    """A facet grid per label of every dim not on the grid (e.g. per seed: a failed replicate is not hidden),
    each with a CSV of its panels' run ids and status (which file a panel shows, why one is empty)."""
    if not job.collection.dims:
        raise NotApplicable("a single run has no sweep dims to facet")
    if not job.two_d:
        raise NotApplicable("fields are drawn for 2-D runs only")
    points = job.collection.points
    rows, cols = default_facets(points, job.rows, job.cols, prefer=tuple(job.non_seed_dims()))
    held = [d for d in job.collection.dims if d not in (rows, cols)]
    sweep = job.collection.combined(time=_facet_time(job))
    failure_times = job.collection.failure_times()
    layout = "facets_" + "-x-".join(d for d in (rows, cols) if d)
    for labels in itertools.product(*(points[d].values.tolist() for d in held)):
        select = dict(zip(held, labels))
        panels, _ = fix_dims(points, job.collection.dims, (rows, cols), select)
        name = layout + "".join(f"_{k}{_short(v)}" for k, v in select.items())
        job.save(
            facet_snapshots(sweep, rows, cols, select=select, requested=job.time, failure_times=failure_times),
            _safe(name),
            panels.to_dataframe(),
        )


def _facet_time(job: PlotJob) -> float | None:
    """The saved field time nearest to --time (default: the last saved), None if no run completed."""
    times = job.collection.field_times(completed_only=False)
    if not times.size:
        return None
    target = job.time if job.time is not None else times[-1]
    return float(times[abs(times - target).argmin()])


def _metric_axes(job: PlotJob) -> tuple[str | None, str | None]:
    """(x, hue) of the metric plots: --cols and --rows, else the first and second non-seed sweep dims."""
    ranked = [d for d in job.non_seed_dims() if d not in (job.rows, job.cols)]
    x = job.cols or (ranked.pop(0) if ranked else None)
    hue = job.rows or (ranked.pop(0) if ranked else None)
    return x, hue


def _held(job: PlotJob, *shown) -> list[dict]:
    """One {dim: label} per combination of the non-seed sweep dims not in ``shown`` (the replicates are
    pooled): a metric plot per VEGF profile, not of the first one only."""
    held = [d for d in job.non_seed_dims() if d not in shown]
    points = job.collection.points
    return [dict(zip(held, labels)) for labels in itertools.product(*(points[d].values.tolist() for d in held))]


def _held_suffix(select: dict) -> str:
    return "".join(f"_{k}{_short(v)}" for k, v in select.items())


def _metric(job: PlotJob) -> None:
    x, hue = _metric_axes(job)
    if x is None:
        raise NotApplicable("needs a swept parameter (a sweep dim other than the seed)")
    for select in _held(job, x, hue):
        for name in job.metrics:
            values = metric_vs_parameter_values(job.metric_values, name, x, hue, job.time, select=select)
            job.save(
                metric_vs_parameter(job.metric_values, name, x, hue, job.time, select=select),
                _safe(f"metric_{name}_vs_{x}{_held_suffix(select)}"),
                values.to_dataframe(),
            )


def _metric_time(job: PlotJob) -> None:
    """Each metric over time, coloured by --rows, else by the first non-seed sweep dim (none for one run)."""
    hue = job.rows or next(iter(job.non_seed_dims()), None)
    for select in _held(job, hue):
        for name in job.metrics:
            values = metric_over_time_values(job.metric_values, name, hue, select=select)
            suffix = (f"_by_{hue}" if hue else "") + _held_suffix(select)
            job.save(
                metric_over_time(job.metric_values, name, hue, select=select),
                _safe(f"metric-time_{name}{suffix}"),
                values[["mean", "std", "n"]].to_dataframe(),
            )


def _analysis_table(job: PlotJob, name: str, command: str, remedy: str) -> xr.Dataset:
    """A table of analysis/, checked (``derived.read_table``, ``derived.stale_problem``): else an error naming it."""

    path = analysis_path(job.folder, name) if job.folder is not None else None
    if path is None or not path.is_file():
        raise NotApplicable(f"no analysis/{name} in the folder ({command})")
    table = read_table(path, remedy)
    if problem := stale_problem(table, job.folder):
        raise CorruptFileError(path, problem, remedy)
    return table


def _sensitivity(job: PlotJob) -> None:
    """The charts of ``angio-sweep sensitivity``, redrawn from the folder's analysis/sensitivity.nc."""

    table = _analysis_table(
        job,
        "sensitivity.nc",
        "a morris or sobol design: run 'angio-sweep sensitivity DIR'",
        "'angio-sweep sensitivity DIR' writes it again",
    )
    job.written.extend(chart_sensitivity(table, job.out))


def _explore(job: PlotJob) -> None:
    """The metric at every probe of an [explore] search, and the thresholds found."""

    table = _analysis_table(
        job,
        "explore.nc",
        "written by 'angio-sweep run' of a file with an [explore] section",
        "'angio-sweep run' on the experiment file writes it again",
    )
    frame = table[["probe_search", "probe_value", "probe_metric", "probe_spread"]].to_dataframe()
    frame["search"] = [str(table["search"].values[i]) for i in frame["probe_search"]]
    job.save(explore_figure(table), "explore", frame.drop(columns="probe_search"))


RUN_DRAWERS: dict[str, Callable[[PlotJob, xr.Dataset, str], None]] = {
    "snapshots": _snapshots,
    "H": _h,
    "trajectories": _trajectories,
    "vegf": _vegf,
    "animation": _animation,
}


SWEEP_DRAWERS: dict[str, Callable[[PlotJob], None]] = {
    "paired": _paired,
    "mu-comparison": _mu_comparison,
    "facets": _facets,
    "metric": _metric,
    "metric-time": _metric_time,
    "sensitivity": _sensitivity,
    "explore": _explore,
}


FIELD_KINDS = ("snapshots", "H", "vegf", "animation")  # draw (x, y) fields: 2-D runs only
