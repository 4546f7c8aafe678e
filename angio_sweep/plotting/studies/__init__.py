"""Charts of a study, from its results table alone (matplotlib, Agg canvas, no pyplot state).

- ``workprecision``: error against compute time (work-precision diagrams), and
  error against dt and dx with the fitted orders;
- ``headline``: how much sooner the fastest method reaches an error level than py-pde's solvers;
- ``stability``: per method, the (dx, dt) map of stable runs and failures by kind;
- ``style``: what they share (figures, method styles, log-log axes, layout).

``study_charts(study, table, folder)`` draws every chart of a study into the folder's ``figures/``.
"""

from __future__ import annotations

from pathlib import Path

from ...sweep.folder import FIGURES_DIR
from ...sweep.integrity import inside_folder
from .headline import headline_ratio, headline_text, total_headline_text
from .stability import chart_stability, stability_figure
from .style import method_styles, save
from .workprecision import chart_study, dt_order_figure, dx_order_figure, workprecision_figure

__all__ = [
    "chart_stability",
    "chart_study",
    "dt_order_figure",
    "dx_order_figure",
    "headline_ratio",
    "headline_text",
    "method_styles",
    "save",
    "stability_figure",
    "study_charts",
    "total_headline_text",
    "workprecision_figure",
]


def study_charts(study, table, folder, out=None) -> list[Path]:
    """The study's charts from its table, into ``out`` (default: the folder's ``figures/``)."""
    # figures/ a symbolic link: refused, naming it
    out = Path(out) if out is not None else inside_folder(folder, FIGURES_DIR)
    if study.kind == "stability":
        return chart_stability(table, out)
    return chart_study(table, out, measures=study.measures, times=study.chart_times)
