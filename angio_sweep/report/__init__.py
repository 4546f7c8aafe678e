"""The report of a results folder: one self-contained HTML page (``angio-sweep report DIR``, ``cli.report``).

It shows the sweep's axes, each run's state (failures with their reasons), the
figures of ``plotting`` embedded as data URIs, the metrics of ``analysis``, the
sensitivity, explore or study tables where the folder has them, and the
provenance recorded in the run files and the manifest. ``write_report`` writes it
atomically to ``<DIR>/report.html``.

Layer 8 of 9, between ``cli`` and ``plotting | bench`` (pyproject's import-linter contract): imports
``plotting`` and the layers below it, never ``cli``.
"""

from .build import REPORT_NAME, ReportError, build_report, write_report
from .figures import REPORT_KINDS

__all__ = ["REPORT_KINDS", "REPORT_NAME", "ReportError", "build_report", "write_report"]
