"""A study's table: built from the run files of its finished (or partly finished) sweep folder.

The work-precision table (``analysis.workprecision``) or the stability table
(``analysis.stability``), by the study's kind, written to the folder's
``analysis/`` (netCDF and CSV, atomically) and read back from there.
"""

from __future__ import annotations

import tomllib
import warnings
from pathlib import Path

import xarray as xr

from ..sweep.derived import stale_problem, stamp
from ..sweep.experiment import experiment_from_document
from ..sweep.folder import analysis_path, read_manifest
from ..sweep.folder_errors import CorruptRunWarning, FolderFileError
from ..sweep.runfile import run_path
from ..sweep.study import Study
from . import stability, workprecision

_KINDS = {"work-precision": workprecision, "stability": stability}


def _module(study: Study):
    return _KINDS[study.kind]


def table_path(study: Study, folder) -> Path:
    return analysis_path(folder, _module(study).TABLE_NAME)


def build(study: Study, folder) -> xr.Dataset:
    """The study's table from the run files in ``folder`` (missing runs are rows marked 'missing')."""
    paths = {r.run_id: run_path(folder, r.run_id) for r in study.runs}
    return _module(study).build_table(study, paths)


def write(study: Study, table: xr.Dataset, folder) -> tuple[Path, Path]:
    """The table (netCDF, CSV); a work-precision study also gets its total-error table (Markdown)."""
    stamp(table, folder)  # the digest of the runs it derives from: ``read`` builds a stale table again
    if study.kind == "work-precision":
        workprecision.write_total_error(table, analysis_path(folder, ""))
    return _module(study).write_table(table, analysis_path(folder, ""))


def tabulate(study: Study, folder) -> tuple[xr.Dataset, tuple[Path, Path]]:
    """Build and write the table of ``study`` from ``folder``; (table, (nc path, csv path))."""
    table = build(study, folder)
    return table, write(study, table, folder)


def read(study: Study, folder) -> xr.Dataset:
    """The table written by ``tabulate``; FileNotFoundError naming it if there is none yet.

    A table that is damaged (``derived.read_table``) or that the runs no longer match (``derived.stale_problem``)
    is built again from the runs, with a ``CorruptRunWarning`` naming it: it is derived, never the truth."""
    path = table_path(study, folder)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no study table yet (run the study: angio-sweep run FILE)")
    try:
        table = _module(study).read_table(path)
        problem = stale_problem(table, folder)
    except FolderFileError as err:
        problem = err.reason
    if problem is None:
        return table
    warnings.warn(f"{path}: {problem}; built again from the runs", CorruptRunWarning, stacklevel=2)
    return tabulate(study, folder)[0]


def read_or_tabulate(study: Study, folder) -> xr.Dataset:
    """The study's table as written, else built from its runs now (and written)."""
    try:
        return read(study, folder)
    except FileNotFoundError:
        return tabulate(study, folder)[0]


def study_of_folder(folder, manifest: dict | None = None) -> Study | None:
    """The study a results folder holds (from the experiment text its manifest keeps), or None for a sweep."""
    manifest = manifest if manifest is not None else read_manifest(folder)
    if not manifest.get("study"):
        return None
    text = manifest.get("experiment_text", "")
    experiment = experiment_from_document(tomllib.loads(text), manifest.get("experiment_file", str(folder)), text)
    return experiment.study
