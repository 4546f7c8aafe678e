"""Figures of runs and sweeps: the paper's figure set, faceted comparisons, metric plots, animations.

Every figure function takes datasets (a run from ``simulate.run``/``runfile.read_run``,
or a combined sweep from :func:`load_collection`) and returns a
``matplotlib.figure.Figure`` on its own Agg canvas: nothing touches pyplot's
global state, so figures can be drawn in threads, tests and notebooks alike.
``plot_folder`` draws everything a results folder supports (``angio-sweep plot``,
``cli.plot``); ``studies`` draws a study's charts from its table.

Layer 7 of 9, beside ``bench``: imports ``analysis`` and the layers below it, never ``bench`` or ``cli``.
"""

from .animation import animate_run
from .cells import paired_difference, x_trajectories
from .collection import Collection, load_collection
from .facets import facet_snapshots
from .fields import cell_kernel_field, field_snapshots, h_snapshots, vegf_figure
from .folder import KINDS, plot_folder
from .metric_plots import metric_over_time, metric_vs_parameter, sweep_metrics
from .paper import fields_with_trajectories

__all__ = [
    "KINDS",
    "Collection",
    "animate_run",
    "cell_kernel_field",
    "facet_snapshots",
    "field_snapshots",
    "fields_with_trajectories",
    "h_snapshots",
    "load_collection",
    "metric_over_time",
    "metric_vs_parameter",
    "paired_difference",
    "plot_folder",
    "sweep_metrics",
    "vegf_figure",
    "x_trajectories",
]
