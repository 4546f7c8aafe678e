"""``plot_folder``: every figure that a results folder supports, into ``<DIR>/figures/``.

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
facets show the failed runs as marked empty panels. The kinds are drawn by
``kinds``, for a ``job.PlotJob``; ``angio-sweep plot`` is ``cli.plot``.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import xarray as xr

from ..sweep.integrity import inside_folder
from ._common import unsaved_note
from .collection import Collection, load_collection
from .job import DEFAULT_METRICS, FIGURES, SMALL_SWEEP, NotApplicable, PlotJob, _safe, _short
from .kinds import FIELD_KINDS, RUN_DRAWERS, SWEEP_DRAWERS

_logger = logging.getLogger(__name__)


RUN_KINDS = ("snapshots", "H", "trajectories", "vegf", "animation")


KINDS = (*RUN_KINDS, "paired", "mu-comparison", "facets", "metric", "metric-time", "sensitivity", "explore")


def _check_dims(collection: Collection, *dims) -> None:
    for dim in dims:
        if dim is not None and dim not in collection.dims:
            raise ValueError(f"'{dim}' is not a sweep dimension; the sweep has: {', '.join(collection.dims) or 'none'}")


def _check_metrics(values: xr.Dataset, names) -> None:
    known = sorted(k for k in values.data_vars if k not in ("status", "failure_reason"))
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown metric(s) {', '.join(unknown)}; expected some of: {', '.join(known)}")


def prepare_job(
    folder, kinds=None, out=None, rows=None, cols=None, metrics=None, runs=None, times=None, selections=()
) -> tuple:
    """The job and its kinds, after every check of the input (so that bad input draws nothing).

    ``selections``: (dim, label) pairs (``--sel M=0``): the runs at those labels only, the dims dropped;
    their figures go to a folder of their own, figures/M=0/ (unless ``out``), so that no selection's
    figures replace another's."""
    whole = load_collection(folder)
    collection = whole.select(selections)
    chosen = [d for d in whole.dims if d not in collection.dims]
    if chosen and out is None:
        out = (
            Path(folder)
            / FIGURES
            / _safe("_".join(f"{d}={_short(collection.points[d].values.item())}" for d in chosen))
        )
    first = Path(folder)
    kinds = tuple(kinds) if kinds else KINDS
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise ValueError(f"unknown figure kind(s) {', '.join(unknown)}; expected some of: {', '.join(KINDS)}")
    _check_dims(collection, rows, cols)
    job = PlotJob(
        collection,
        Path(out) if out is not None else inside_folder(first, FIGURES),  # figures/ a link: refused
        first,
        rows,
        cols,
        tuple(metrics) if metrics else DEFAULT_METRICS,
        tuple(runs or ()),
        tuple(float(t) for t in times) if times else None,
    )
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


def draw_job(job: PlotJob, kinds) -> PlotJob:
    """Every kind in turn, the per-run ones run by run (each file read once); kinds that this
    folder cannot support are noted in ``job.skipped``."""
    job.out.mkdir(parents=True, exist_ok=True)
    per_run = [k for k in kinds if k in RUN_DRAWERS]
    ids = job.collection.run_ids()
    if per_run and not job.runs and len(ids) > SMALL_SWEEP:
        job.skipped.append(
            f"{', '.join(per_run)} of {len(ids) - 1} of the {len(ids)} runs: a sweep of more than "
            f"{SMALL_SWEEP} runs gets the per-run figures of its first completed run only "
            f"(--run all for every run, --run ID for one)"
        )
    for rid in job.selected_runs() if per_run else ():
        ds, slug = job.collection.run(rid), job.slug(rid)
        for kind in per_run:
            if kind in FIELD_KINDS and ds.attrs.get("dim", 2) != 2:
                job.skipped.append(f"{kind} of {slug}: fields are drawn for 2-D runs only")
                continue
            RUN_DRAWERS[kind](job, ds, slug)
    for kind in (k for k in kinds if k in SWEEP_DRAWERS):
        try:
            SWEEP_DRAWERS[kind](job)
        except NotApplicable as why:
            job.skipped.append(f"{kind}: {why}")
    for note in job.skipped:
        _logger.info("skipped %s", note)
    for note in job.warnings:
        _logger.info("warning: %s", note)
    return job


def plot_folder(folder, kinds=None, out=None, rows=None, cols=None, metrics=None, runs=None, times=None) -> list[Path]:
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
    job = draw_job(*prepare_job(folder, kinds, out, rows, cols, metrics, runs, times))
    for note in job.warnings:
        warnings.warn(note, stacklevel=2)
    return job.written
