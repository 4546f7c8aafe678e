"""``plot_folder`` and ``angio-sweep plot``: every figure that a results folder supports, into ``<DIR>/figures/``.

Figure kinds come in three groups:

* per run (``snapshots``, ``H``, ``trajectories``, ``vegf``, ``animation``): for the
  runs named by ``runs`` (``"all"`` for every run); by default every run of a
  sweep of up to ``SMALL_SWEEP`` runs (each paper experiment: Figs 1-4 are two
  runs, 5-8 two, 9-13 three), else the first completed run in sweep order, with
  a note saying so; ``vegf`` is skipped (with a note) for a run without VEGF (c = 0);
* across runs of the paper (``paired``: Fig 8, M = 0 minus M = 1 at the same
  seed; ``mu-comparison``: Figs 11-13, a column per mu);
* across any sweep (``facets``, ``metric``, ``metric-time``); the metric plots are
  drawn once per label of every swept parameter that is neither their x axis nor
  their colour (e.g. per VEGF profile of the paper sweep), the replicates pooled;
* from the folder's analysis tables (``sensitivity``: the mu*-sigma or S1/ST charts of
  ``analysis/sensitivity.nc``, written by ``angio-sweep sensitivity``; ``explore``: the
  metric at every probe of an ``[explore]`` search and the thresholds, ``analysis/explore.nc``).

Times: ``times`` not saved in the runs are drawn at the nearest saved time, with
a warning on stderr (``job.warnings``) and a line in the figure's title.

A kind the folder cannot support (no M dim for ``paired``, a partner run that
failed, no completed run for the metrics) is skipped with a note, never an
error: a folder with failed runs still gets all the figures it can, and the
facets show the failed runs as marked empty panels.
"""

from __future__ import annotations

import argparse
import itertools
import logging
import re
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import xarray as xr

from ..sweep.folder import MANIFEST
from ._common import SEED, fix_dims, is_saved, save, unsaved_note
from .animation import animate_run
from .cells import paired_difference, paired_values, trajectory_table, x_trajectories
from .collection import Collection, load_collection
from .facets import default_facets, facet_snapshots
from .fields import field_snapshots, h_snapshots, vegf_figure
from .metric_plots import (metric_over_time, metric_over_time_values, metric_vs_parameter,
                           metric_vs_parameter_values)
from .paper import F_TIME, fields_with_trajectories

_logger = logging.getLogger(__name__)

RUN_KINDS = ("snapshots", "H", "trajectories", "vegf", "animation")
KINDS = (*RUN_KINDS, "paired", "mu-comparison", "facets", "metric", "metric-time", "sensitivity", "explore")
DEFAULT_METRICS = ("vessel_area", "vessel_length", "branch_points", "mean_x")
SMALL_SWEEP = 6  # sweeps of up to this many runs get the per-run figures of every run by default
FIGURES = "figures"
EXIT_OK, EXIT_INVALID = 0, 2


class NotApplicable(Exception):
    """This folder cannot give this figure (the reason is the message); the other kinds go on."""


@dataclass
class _Job:
    """One ``plot_folder`` call: the runs, the options, and what has been written or skipped so far."""

    collection: Collection
    out: Path
    folder: Path | None = None  # the results folder (its analysis/ tables: sensitivity, explore)
    rows: str | None = None
    cols: str | None = None
    metrics: tuple[str, ...] = DEFAULT_METRICS
    runs: tuple[str, ...] = ()
    times: tuple[float, ...] | None = None
    written: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    vegf_drawn: dict = field(default_factory=dict)  # VEGF profile -> the slug of the run it was drawn for

    @property
    def time(self) -> float | None:
        """The time of single-time figures: the last of ``times``."""
        return self.times[-1] if self.times else None

    @cached_property
    def metric_values(self) -> xr.Dataset:
        """The metrics of every completed run over the sweep dims (vessel metrics need 2-D runs)."""
        if not self.any_completed:
            raise NotApplicable("no completed run to measure")
        if not self.two_d:
            raise NotApplicable("the vessel metrics are 2-D only")
        return self.collection.metrics()

    @property
    def two_d(self) -> bool:
        return all(h.get("dim", 2) == 2 for h in self.collection.headers.values())

    @property
    def any_completed(self) -> bool:
        return bool((self.collection.points["status"] == "completed").any())

    def save(self, fig, name: str, table=None) -> None:
        """Save ``fig`` as ``name``.png, and ``table`` (a DataFrame or Dataset) as ``name``.csv beside it."""
        self.written.append(save(fig, self.out / f"{name}.png"))
        if table is not None:
            frame = table.to_dataframe() if isinstance(table, xr.Dataset) else table
            frame.to_csv(self.out / f"{name}.csv")
            self.written.append(self.out / f"{name}.csv")

    def slug(self, run_id: str) -> str:
        """A file-name part naming a run: its sweep coordinates, or the experiment name for a lone run."""
        coords = self.collection.coords_of(run_id)
        if not coords:
            return _safe(self.collection.name or run_id)
        return _safe("_".join(f"{k}{_short(v)}" for k, v in coords.items()))

    def selected_runs(self) -> list[str]:
        """``runs``, "all", or by default every run of a small sweep (up to ``SMALL_SWEEP``), else the first
        completed run (the first run if none completed)."""
        ids = self.collection.run_ids()
        if "all" in self.runs or (not self.runs and len(ids) <= SMALL_SWEEP):
            return ids
        for rid in self.runs:
            if rid not in ids:
                listed = ", ".join(ids[:8]) + (f" and {len(ids) - 8} more" if len(ids) > 8 else "")
                raise ValueError(f"no run '{rid}' in the folder; runs: {listed}")
        if self.runs:
            return list(self.runs)
        done = [rid for rid in ids if self.collection.status(rid) == "completed"]
        return (done or ids)[:1]

    def non_seed_dims(self) -> list[str]:
        """The sweep dims but the seed, those over mu and M first (by their keys, whatever their names)."""
        ranked = [d for d in map(self.collection.key_dim, ("params.mu", "params.M")) if d is not None]
        return ranked + [d for d in self.collection.dims if d not in ranked and d != SEED]


def _short(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=-]+", "-", text).strip("-")


# --- the kinds ---------------------------------------------------------------------------


def _snapshots(job: _Job, ds: xr.Dataset, slug: str) -> None:
    job.save(field_snapshots(ds, job.times), f"snapshots_{slug}")


def _h(job: _Job, ds: xr.Dataset, slug: str) -> None:
    job.save(h_snapshots(ds, job.times), f"H_{slug}")


def _trajectories(job: _Job, ds: xr.Dataset, slug: str) -> None:
    job.save(x_trajectories(ds), f"trajectories_{slug}", trajectory_table(ds))


def _vegf(job: _Job, ds: xr.Dataset, slug: str) -> None:
    if ds.attrs.get("vegf_kind") == "none" or ("c" in ds and float(abs(ds["c"]).max()) == 0.0):
        job.skipped.append(f"vegf of {slug}: no VEGF in this run (c = 0 everywhere)")
        return
    profile = tuple(sorted((k, str(v)) for k, v in ds.attrs.items() if k.startswith("vegf_"))) + \
        (tuple(ds.sizes.items()),)
    if profile in job.vegf_drawn:  # Fig 9 once per profile, not once per run of a mu sweep
        job.skipped.append(f"vegf of {slug}: the same VEGF as vegf_{job.vegf_drawn[profile]}")
        return
    job.vegf_drawn[profile] = slug
    job.save(vegf_figure(ds), f"vegf_{slug}")


def _animation(job: _Job, ds: xr.Dataset, slug: str) -> None:
    job.written.append(animate_run(ds, job.out / f"animation_{slug}"))


def _completed_run(job: _Job, coords: dict) -> xr.Dataset:
    rid = job.collection.run_at(coords)
    status = str(job.collection.points["status"].sel(coords).values.item())
    if status != "completed":
        where = ", ".join(f"{k} = {_short(v)}" for k, v in coords.items())
        raise NotApplicable(f"the run at {where} is {status or 'missing'}")
    return job.collection.run(rid)


def _others(job: _Job, keep: str) -> dict:
    """Every sweep dim but ``keep`` at its first label."""
    points = job.collection.points
    return {d: points[d].values.tolist()[0] for d in job.collection.dims if d != keep}


def _dim_of(job: _Job, key: str, what: str) -> str:
    """The sweep dim whose axis sets ``key`` (any name: the figure follows the key), with two labels or more."""
    dim = job.collection.key_dim(key)
    if dim is None or job.collection.points.sizes[dim] < 2:
        raise NotApplicable(f"needs a sweep axis over {key} with two or more values ({what})")
    return dim


def _paired(job: _Job) -> None:
    """Fig 8 from the two smallest M labels (the ODE model is M = 0) at the first label of the other dims."""
    dim = _dim_of(job, "params.M", "e.g. experiments/fig-5-8-sprouting.toml")
    points = job.collection.points
    a, b = sorted(points[dim].values.tolist())[:2]
    others = _others(job, dim)
    ds_a, ds_b = _completed_run(job, {**others, dim: a}), _completed_run(job, {**others, dim: b})
    names = ("ODE", "PDE") if a == 0 else ("a", "b")
    name = f"paired_{dim}" + "-".join(f"{m:g}" for m in (a, b)) + "".join(f"_{k}{_short(v)}" for k, v in others.items())
    job.save(paired_difference(ds_a, ds_b, names), _safe(name), paired_values(ds_a, ds_b))


def _mu_comparison(job: _Job) -> None:
    """Figs 11-13: a column per mu label that has a run file, the other dims at their first label."""
    dim = _dim_of(job, "params.mu", "Figs 11-13")
    points = job.collection.points
    others = _others(job, dim)
    ids = [job.collection.run_at({**others, dim: mu}) for mu in points[dim].values.tolist()]
    runs = [job.collection.run(rid) for rid in ids if rid in job.collection.paths]
    if not runs:
        raise NotApplicable("no run file for any mu label")
    # default: the paper's t = 30 when every run saved it, else each run's last snapshot
    time = job.time if job.time is not None else (
        F_TIME if all(is_saved(ds["time"].values, F_TIME) for ds in runs) else None)
    name = "mu-comparison" + "".join(f"_{k}{_short(v)}" for k, v in others.items())
    job.save(fields_with_trajectories(runs, time=time), _safe(name))


def _facets(job: _Job) -> None:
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
        job.save(facet_snapshots(sweep, rows, cols, select=select, requested=job.time, failure_times=failure_times),
                 _safe(name), panels.to_dataframe())


def _facet_time(job: _Job) -> float | None:
    """The saved field time nearest to --time (default: the last saved), None if no run completed."""
    times = job.collection.field_times(completed_only=False)
    if not times.size:
        return None
    target = job.time if job.time is not None else times[-1]
    return float(times[abs(times - target).argmin()])


def _metric_axes(job: _Job) -> tuple[str | None, str | None]:
    """(x, hue) of the metric plots: --cols and --rows, else the first and second non-seed sweep dims."""
    ranked = [d for d in job.non_seed_dims() if d not in (job.rows, job.cols)]
    x = job.cols or (ranked.pop(0) if ranked else None)
    hue = job.rows or (ranked.pop(0) if ranked else None)
    return x, hue


def _held(job: _Job, *shown) -> list[dict]:
    """One {dim: label} per combination of the non-seed sweep dims not in ``shown`` (the replicates are
    pooled): a metric plot per VEGF profile, not of the first one only."""
    held = [d for d in job.non_seed_dims() if d not in shown]
    points = job.collection.points
    return [dict(zip(held, labels)) for labels in itertools.product(*(points[d].values.tolist() for d in held))]


def _held_suffix(select: dict) -> str:
    return "".join(f"_{k}{_short(v)}" for k, v in select.items())


def _metric(job: _Job) -> None:
    x, hue = _metric_axes(job)
    if x is None:
        raise NotApplicable("needs a swept parameter (a sweep dim other than the seed)")
    for select in _held(job, x, hue):
        for name in job.metrics:
            values = metric_vs_parameter_values(job.metric_values, name, x, hue, job.time, select=select)
            job.save(metric_vs_parameter(job.metric_values, name, x, hue, job.time, select=select),
                     _safe(f"metric_{name}_vs_{x}{_held_suffix(select)}"), values.to_dataframe())


def _metric_time(job: _Job) -> None:
    """Each metric over time, coloured by --rows, else by the first non-seed sweep dim (none for one run)."""
    hue = job.rows or next(iter(job.non_seed_dims()), None)
    for select in _held(job, hue):
        for name in job.metrics:
            values = metric_over_time_values(job.metric_values, name, hue, select=select)
            suffix = (f"_by_{hue}" if hue else "") + _held_suffix(select)
            job.save(metric_over_time(job.metric_values, name, hue, select=select),
                     _safe(f"metric-time_{name}{suffix}"), values[["mean", "std", "n"]].to_dataframe())


def _analysis_table(job: _Job, name: str, command: str) -> xr.Dataset:
    from ..sweep.folder import analysis_path

    path = analysis_path(job.folder, name) if job.folder is not None else None
    if path is None or not path.is_file():
        raise NotApplicable(f"no analysis/{name} in the folder ({command})")
    with xr.open_dataset(path) as table:
        return table.load()


def _sensitivity(job: _Job) -> None:
    """The charts of ``angio-sweep sensitivity``, redrawn from the folder's analysis/sensitivity.nc."""
    from .sensitivity import chart_sensitivity

    table = _analysis_table(job, "sensitivity.nc", "a morris or sobol design: run 'angio-sweep sensitivity DIR'")
    job.written.extend(chart_sensitivity(table, job.out))


def _explore(job: _Job) -> None:
    """The metric at every probe of an [explore] search, and the thresholds found."""
    from .explore import explore_figure

    table = _analysis_table(job, "explore.nc", "written by 'angio-sweep run' of a file with an [explore] section")
    frame = table[["probe_search", "probe_value", "probe_metric", "probe_spread"]].to_dataframe()
    frame["search"] = [str(table["search"].values[i]) for i in frame["probe_search"]]
    job.save(explore_figure(table), "explore", frame.drop(columns="probe_search"))


_RUN_KINDS: dict[str, Callable[[_Job, xr.Dataset, str], None]] = {
    "snapshots": _snapshots, "H": _h, "trajectories": _trajectories, "vegf": _vegf, "animation": _animation,
}
_SWEEP_KINDS: dict[str, Callable[[_Job], None]] = {
    "paired": _paired, "mu-comparison": _mu_comparison, "facets": _facets, "metric": _metric,
    "metric-time": _metric_time, "sensitivity": _sensitivity, "explore": _explore,
}
FIELD_KINDS = ("snapshots", "H", "vegf", "animation")  # draw (x, y) fields: 2-D runs only


# --- the API and the command -------------------------------------------------------------


def _check_dims(collection: Collection, *dims) -> None:
    for dim in dims:
        if dim is not None and dim not in collection.dims:
            raise ValueError(f"'{dim}' is not a sweep dimension; the sweep has: {', '.join(collection.dims) or 'none'}")


def _check_metrics(values: xr.Dataset, names) -> None:
    known = sorted(k for k in values.data_vars if k not in ("status", "failure_reason"))
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown metric(s) {', '.join(unknown)}; expected some of: {', '.join(known)}")


def _prepare(folder, kinds=None, out=None, rows=None, cols=None, metrics=None, runs=None, times=None) -> tuple:
    """The job and its kinds, after every check of the input (so that bad input draws nothing)."""
    collection = load_collection(folder)
    first = Path(folder)
    kinds = tuple(kinds) if kinds else KINDS
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise ValueError(f"unknown figure kind(s) {', '.join(unknown)}; expected some of: {', '.join(KINDS)}")
    _check_dims(collection, rows, cols)
    job = _Job(collection, Path(out) if out is not None else first / FIGURES, first, rows, cols,
               tuple(metrics) if metrics else DEFAULT_METRICS, tuple(runs or ()),
               tuple(float(t) for t in times) if times else None)
    job.selected_runs()  # raises for an unknown run id
    saved = collection.field_times()
    note = unsaved_note(saved, job.times) if job.times else ""
    if note:
        job.warnings.append(f"--time: {note} (saved field times: {_time_list(saved)})")
    if metrics and {"metric", "metric-time"} & set(kinds) and job.any_completed:
        _check_metrics(job.metric_values, metrics)
    return job, kinds


def _time_list(values) -> str:
    values = [f"{float(v):g}" for v in values]
    return ", ".join(values) if len(values) <= 8 else f"{', '.join(values[:3])}, ..., {', '.join(values[-2:])}"


def _draw(job: _Job, kinds) -> _Job:
    """Every kind in turn, the per-run ones run by run (each file read once); kinds that this
    folder cannot support are noted in ``job.skipped``."""
    job.out.mkdir(parents=True, exist_ok=True)
    per_run = [k for k in kinds if k in _RUN_KINDS]
    ids = job.collection.run_ids()
    if per_run and not job.runs and len(ids) > SMALL_SWEEP:
        job.skipped.append(f"{', '.join(per_run)} of {len(ids) - 1} of the {len(ids)} runs: a sweep of more than "
                           f"{SMALL_SWEEP} runs gets the per-run figures of its first completed run only "
                           f"(--run all for every run, --run ID for one)")
    for rid in job.selected_runs() if per_run else ():
        ds, slug = job.collection.run(rid), job.slug(rid)
        for kind in per_run:
            if kind in FIELD_KINDS and ds.attrs.get("dim", 2) != 2:
                job.skipped.append(f"{kind} of {slug}: fields are drawn for 2-D runs only")
                continue
            _RUN_KINDS[kind](job, ds, slug)
    for kind in (k for k in kinds if k in _SWEEP_KINDS):
        try:
            _SWEEP_KINDS[kind](job)
        except NotApplicable as why:
            job.skipped.append(f"{kind}: {why}")
    for note in job.skipped:
        _logger.info("skipped %s", note)
    for note in job.warnings:
        _logger.info("warning: %s", note)
    return job


def plot_folder(folder, kinds=None, out=None, rows=None, cols=None, metrics=None, runs=None,
                times=None) -> list[Path]:
    """Draw the figures ``kinds`` (default: every kind the folder supports) of a results folder.

    Writes to ``out`` (default ``<folder>/figures/``) and returns the files
    written. ``rows``/``cols``: sweep dims of the facet grid (default mu x M), also the
    colours (``rows``) and the x axis (``cols``) of the metric plots; ``metrics``:
    names from ``metrics.compute_metrics`` (default ``DEFAULT_METRICS``); ``runs``: run
    ids for the per-run kinds, or ``["all"]``; ``times``: the snapshot times, the last
    also the time of the single-time figures (facets, metric vs parameter, Figs 11-13).
    Raises ValueError for an unknown kind, dim, metric or run, FileNotFoundError for
    a folder without runs.
    """
    job = _draw(*_prepare(folder, kinds, out, rows, cols, metrics, runs, times))
    for note in job.warnings:
        warnings.warn(note, stacklevel=2)
    return job.written


DESCRIPTION = "Draw the figures of result folders (failed runs are marked)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``angio-sweep plot`` (for a CLI's subcommand parser; ``plot_command`` runs them)."""
    parser.add_argument("dirs", type=Path, nargs="+", metavar="DIR",
                        help="results folder(s), each drawn into its own figures/ (a study folder: its charts)")
    parser.add_argument("--out", type=Path, metavar="FIGDIR", help="output folder (default: <DIR>/figures/)")
    parser.add_argument("--kind", dest="kinds", action="extend", nargs="+", choices=KINDS, metavar="KIND",
                        help=f"figure kinds (default: all the folder supports): {', '.join(KINDS)}")
    parser.add_argument("--rows", metavar="DIM",
                        help="facet rows (default: mu) and the colours of the metric plots (default: the second "
                             "swept parameter, M in a mu x M sweep)")
    parser.add_argument("--cols", metavar="DIM",
                        help="facet columns (default: M) and the x axis of the metric plots (default: the first "
                             "swept parameter, mu in a mu x M sweep)")
    parser.add_argument("--metric", dest="metrics", action="extend", nargs="+", metavar="NAME",
                        help=f"metrics to plot (default: {', '.join(DEFAULT_METRICS)})")
    parser.add_argument("--run", dest="runs", action="extend", nargs="+", metavar="ID",
                        help="run ids (file names without .nc) for the per-run kinds, or 'all' "
                             f"(default: every run of a sweep of up to {SMALL_SWEEP} runs, else the first completed)")
    parser.add_argument("--time", dest="times", type=float, nargs="+", metavar="T",
                        help="snapshot times; the last is also the time of facets, metric plots and Figs 11-13 "
                             "(default: spread over the run; the last saved; t = 30 for Figs 11-13 if saved). A time "
                             "that is not saved is drawn at the nearest saved one, with a warning")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="angio-sweep plot", description=DESCRIPTION)
    add_arguments(parser)
    return parser


def _study_charts(folder: Path) -> list[Path] | None:
    """A study folder's charts from its table (built from its runs if it has none yet); None for a sweep."""
    from ..analysis import study_tables

    if not (folder / MANIFEST).is_file():
        return None
    study = study_tables.study_of_folder(folder)
    if study is None:
        return None
    try:
        table = study_tables.read(study, folder)
    except FileNotFoundError:
        table = study_tables.tabulate(study, folder)[0]
    return study_tables.charts(study, table, folder)


def plot_command(args: argparse.Namespace) -> int:
    """Run parsed ``add_arguments`` arguments: 0 when the figures are written, 2 for invalid input."""
    jobs = []
    try:
        for folder in args.dirs:
            charts = _study_charts(Path(folder)) if folder.is_dir() else None
            if charts is not None:
                jobs.append(charts)
                continue
            jobs.append(_prepare(folder, args.kinds, args.out, args.rows, args.cols, args.metrics, args.runs,
                                 args.times))
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    for job in jobs:
        if isinstance(job, list):
            print("\n".join(map(str, job)))
            continue
        done = _draw(*job)
        for note in done.warnings:
            print(f"warning: {note}", file=sys.stderr)
        for path in done.written:
            print(path)
        for note in done.skipped:
            print(f"skipped {note}", file=sys.stderr)
    return EXIT_OK


def plot_main(argv=None) -> int:
    """``angio-sweep plot``: 0 when the figures are written, 2 for invalid input (one line on stderr)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # --help, or a usage error argparse has already reported
        return int(stop.code or 0)
    return plot_command(args)
