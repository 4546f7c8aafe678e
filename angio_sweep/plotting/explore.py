"""The chart of a transition search (``[explore]``, ``analysis/explore.nc``): the metric at every probe, the level,
and where each search located the crossing."""

from __future__ import annotations

import numpy as np
import xarray as xr

from ._common import new_figure


def explore_figure(table: xr.Dataset):
    """The mean metric (replicate spread as bars) against the searched value, one colour per search, with the
    level and each search's final bracket shaded."""
    fig = new_figure(6.4, 4.4)
    ax = fig.subplots()
    a = table.attrs
    for i, label in enumerate(table["search"].values.tolist()):
        pick = table["probe_search"].values == i
        x, y, s = (table[v].values[pick] for v in ("probe_value", "probe_metric", "probe_spread"))
        order = np.argsort(x)
        name = f"{a['over_key'].split('.')[-1]} = {label}" if a.get("over_key") else "search"
        line = ax.errorbar(
            x[order],
            y[order],
            yerr=s[order],
            marker="o",
            markersize=4,
            capsize=3,
            linewidth=1,
            label=f"{name}: {table['outcome'].values[i]}",
        )
        low, high = float(table["low"].values[i]), float(table["high"].values[i])
        if table["outcome"].values[i] == "converged":
            ax.axvspan(low, high, color=line[0].get_color(), alpha=0.25, linewidth=0)
            ax.annotate(
                f"{float(table['threshold'].values[i]):.3g}",
                (float(table["threshold"].values[i]), a["level"]),
                textcoords="offset points",
                xytext=(4, 6 + 12 * i),
                fontsize=8,
                color=line[0].get_color(),
            )
    ax.axhline(a["level"], color="0.4", linewidth=0.8, linestyle="--", label=f"level {a['level']:g}")
    if a.get("scale") == "log":
        ax.set_xscale("log")
    key = a["key"].split(".")[-1]
    ax.set_xlabel(f"{key} (shaded: the final bracket; number: its midpoint)")
    ax.set_ylabel(f"{a['metric']} at t = {a['time']:g} (mean over {a['replicates']} seeds; bars: sd)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(
        f"{a['experiment']}: where {a['metric']} crosses {a['level']:g}, bisection in "
        f"{'log10 ' if a.get('scale') == 'log' else ''}{key} to {a['tol']:g}",
        fontsize=9,
    )
    return fig
