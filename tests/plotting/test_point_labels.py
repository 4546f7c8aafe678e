"""The work-precision chart's point labels sit clear of every marker and of each other."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from angio_sweep.plotting.studies.style import POINT_LABEL, _annotate
from angio_sweep.plotting.studies.workprecision import _marker_boxes, _place_labels


def _crowded_panel():
    """Two methods whose points nearly coincide up and to the right, where a label goes first."""
    fig = Figure(figsize=(4, 3), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.set_xscale("log")
    ax.set_yscale("log")
    x = np.array([1.0, 2.0, 4.0, 8.0])
    for k, (y, colour) in enumerate(((1e-2 / x, "C0"), (1.25e-2 / x, "C1"))):
        ax.plot(x * (1.06 if k else 1.0), y, marker="o", ms=5, color=colour)
        for xi, yi in zip(x * (1.06 if k else 1.0), y):
            _annotate(ax, xi, yi, f"{yi:.2g}, 64²", colour)
    ax.set_xlim(0.5, 20)
    ax.set_ylim(5e-4, 5e-2)
    return fig, ax


def test_labels_cover_no_marker_and_no_other_label():
    fig, ax = _crowded_panel()
    _place_labels(fig)
    renderer = fig.canvas.get_renderer()
    markers = _marker_boxes(ax, renderer)
    shown = [t.get_window_extent(renderer) for t in ax.texts if t.get_gid() == POINT_LABEL and t.get_visible()]
    assert len(shown) >= 6  # most labels find a free place
    for i, box in enumerate(shown):
        assert not any(box.overlaps(m) for m in markers), i
        assert not any(box.overlaps(other) for other in shown[:i]), i
        assert ax.bbox.contains(box.x0, box.y0) and ax.bbox.contains(box.x1, box.y1)


def test_the_first_place_is_kept_where_it_is_free():
    fig = Figure(figsize=(4, 3), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.plot([1.0, 10.0], [1.0, 10.0], marker="o", ms=5, ls="none")
    _annotate(ax, 1.0, 1.0, "0.002, 64²", "C0")
    ax.set_xlim(0, 12)
    ax.set_ylim(0, 12)
    _place_labels(fig)
    (text,) = ax.texts
    assert text.get_visible() and tuple(text.xyann) == (5, 3) and text.get_horizontalalignment() == "left"


def test_a_label_leaves_a_line_that_crosses_its_first_place():
    fig = Figure(figsize=(4, 3), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.plot([1.0, 10.0], [1.0, 10.0], marker="o", ms=5)  # up and to the right: through the first place
    _annotate(ax, 1.0, 1.0, "0.002, 64²", "C0")
    ax.set_xlim(0, 12)
    ax.set_ylim(0, 12)
    _place_labels(fig)
    (text,) = ax.texts
    assert text.get_visible() and tuple(text.xyann) == (5, -3)
