"""``write_report``: the report of a results folder, ``<DIR>/report.html``, written atomically.

The page is built whole in memory, then written by ``sweep.atomic.write_atomic``:
it appears complete or not at all, and a failed write (a read-only folder, a
full disk) leaves no temporary. Errors are ``ReportError``, whose message names
the folder.
"""

from __future__ import annotations

import datetime
import errno
import tempfile
from pathlib import Path

from .._version import __version__
from ..plotting.collection import load_collection
from ..sweep.atomic import ResultsWriteError, write_atomic
from ..sweep.folder import read_manifest
from ..sweep.status import sweep_states
from . import html, sections
from .figures import Figures, study_figures, study_table, sweep_figures

REPORT_NAME = "report.html"
WRITE_ERRORS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM)


class ReportError(Exception):
    """The report cannot be made or written; the message names the folder and why."""


def build_report(folder, kinds=None) -> str:
    """The HTML page of a results folder (a sweep, a sampling design, an [explore] search or a study).

    ``kinds``: the figure kinds of a sweep (default: all the folder supports but animations, ``default_kinds``).
    """
    folder = Path(folder)
    manifest = read_manifest(folder)
    states = sweep_states(folder, manifest["runs"], verify=True)  # as 'angio-sweep status' reports them
    found = study_table(folder, manifest)
    job = None
    with tempfile.TemporaryDirectory(prefix="angio-sweep-report-") as tmp:
        try:
            if found is not None:
                drawn, headers = study_figures(folder, *found, Path(tmp)), load_collection(folder).headers
            else:
                job = sweep_figures(folder, manifest, Path(tmp), kinds)
                drawn, headers = Figures.of(job), job.collection.headers
        except FileNotFoundError as why:  # no readable run file yet: the runs table says where each stands
            drawn, headers = Figures(skipped=[str(why)]), {}
    parts = [sections.overview(folder, manifest, states), sections.runs(manifest, states), sections.figures(drawn)]
    if job is not None:
        parts.append(sections.metrics(manifest, job))
    optional = [sections.sensitivity_section(folder), sections.explore_section(folder)]
    if found is not None:
        optional.append(sections.study_section(*found))
    parts += [p for p in optional if p is not None]
    parts.append(sections.provenance(manifest, headers))
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    subtitle = f"The results folder {folder.resolve()}/, reported at {now} by angio-sweep {__version__}."
    return html.page(f"angio-sweep report: {manifest['experiment']}", subtitle, parts)


def write_report(folder, kinds=None) -> Path:
    """Write ``<folder>/report.html`` and return its path; ReportError (naming the folder) if it cannot."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ReportError(f"{folder}: {'not a folder' if folder.exists() else 'no such folder'}")
    path = folder / REPORT_NAME
    _check_writable(folder)
    try:
        text = build_report(folder, kinds)
    except (FileNotFoundError, ValueError) as err:
        raise ReportError(str(err)) from None
    except OSError as err:
        if err.errno in WRITE_ERRORS:  # e.g. the metrics cache on a disk that just filled up
            raise ReportError(
                f"{ResultsWriteError(folder, 'the metrics cache', err).reason}; nothing was written"
            ) from None
        raise ReportError(f"{folder}/: cannot make the report: {err}") from None
    try:
        return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    except OSError as err:
        raise ReportError(f"{ResultsWriteError(folder, REPORT_NAME, err).reason}; nothing was written") from None


def _check_writable(folder: Path) -> None:
    """Fail before the figures are drawn where the report could not be written (a read-only folder):
    an unnamed temporary file (O_TMPFILE on Linux), gone when closed."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        raise ReportError(f"{ResultsWriteError(folder, REPORT_NAME, err).reason}; nothing was written") from None
