"""The report's figures: drawn by ``plotting`` (the figures of ``angio-sweep plot``), embedded as data URIs.

They are drawn into a temporary folder outside the results folder and read back,
so that the report leaves nothing beside itself (the folder's own ``figures/`` are
not touched) and the page is one file that can be moved or mailed whole.
Animations are left out: an mp4 per run would make the page many times larger.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass, field
from pathlib import Path

from ..analysis import study_tables
from ..plotting.folder import KINDS, draw_job, prepare_job
from ..plotting.job import PlotJob
from ..sweep import explore
from ..sweep.folder import analysis_path

REPORT_KINDS = tuple(k for k in KINDS if k != "animation")


@dataclass
class Figures:
    """The embedded figures (caption, data URI) and the kinds the folder could not give, with why."""

    images: list[tuple[str, str]] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @classmethod
    def of(cls, job: PlotJob) -> Figures:
        return cls(_embedded(job.written), list(job.skipped), list(job.warnings))


def data_uri(png: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode("ascii")


def _embedded(written) -> list[tuple[str, str]]:
    return [(Path(p).stem, data_uri(Path(p))) for p in written if Path(p).suffix == ".png"]


def default_kinds(folder: Path, manifest: dict) -> tuple[str, ...]:
    """``REPORT_KINDS`` but the charts of tables the folder cannot have: sensitivity without a morris or sobol
    design (with one, a missing table is noted: 'angio-sweep sensitivity' writes it), explore without a search."""
    design = (manifest.get("design") or {}).get("kind")
    drop = {"sensitivity"} if design not in ("morris", "sobol") else set()
    if not analysis_path(folder, explore.TABLE_NAME).is_file():  # written by every run of an [explore] file
        drop.add("explore")
    return tuple(k for k in REPORT_KINDS if k not in drop)


def sweep_figures(folder: Path, manifest: dict, tmp: Path, kinds=None) -> PlotJob:
    """The figures ``kinds`` (default: ``default_kinds``) the folder supports, drawn into ``tmp`` (the job: what
    was written, what skipped and why)."""
    return draw_job(*prepare_job(folder, kinds or default_kinds(folder, manifest), tmp))


def study_figures(folder: Path, study, table, tmp: Path) -> Figures:
    """A study's charts (those of ``angio-sweep study``), drawn into ``tmp``."""
    from ..plotting.studies import study_charts  # study folders only

    return Figures(_embedded(study_charts(study, table, folder, out=tmp)))


def study_table(folder: Path, manifest: dict):
    """(the study, its table) of a study folder (the table built from the runs if it has none yet), else None."""
    study = study_tables.study_of_folder(folder, manifest)
    if study is None:
        return None
    return study, study_tables.read_or_tabulate(study, folder)
