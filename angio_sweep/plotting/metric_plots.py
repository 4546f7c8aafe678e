"""Metrics across a sweep: metric versus a parameter with the spread over replicates, metric over time by a dim.

Both take metrics over the sweep dims with the runs' ``status``, NaN where a run did
not complete: ``Collection.metrics()`` (from the folders' metrics caches) or
:func:`sweep_metrics` of a combined dataset in hand. The values each figure plots
come from a ``*_values`` function returning a Dataset, which ``plot_folder``
writes as a CSV sidecar: the numbers behind a curve are one file away.
"""

from __future__ import annotations

import re

import numpy as np
import xarray as xr
from matplotlib import colormaps
from matplotlib.figure import Figure

from ..analysis import metrics
from ..analysis.ensemble import replicate_stats
from ._common import SEED, coord_label, fix_dims, fmt, nearest_time, new_figure, parameter_text, suptitle, units_label

STATUS_VARIABLES = ("status", "failure_reason")
LINESTYLES = ("-", "--", ":", "-.")
LOG_SPAN = 20.0  # a positive parameter spanning this factor or more goes on a log axis (mu = 1, 10, 100)


def on_points(values: xr.Dataset, points: xr.Dataset, units: dict[str, str]) -> xr.Dataset:
    """Metric values over the sweep dims, NaN where a run did not complete, with the runs' status attached.

    ``fix_dims`` and the titles need the status; ``units`` (sweep dim -> units of
    the swept parameter) label the parameter axes.
    """
    values = values.where(points["status"] == "completed").assign({k: points[k] for k in STATUS_VARIABLES})
    for dim, unit in units.items():
        values[dim].attrs["units"] = unit
    return values.assign_attrs(name=points.attrs.get("name", "sweep"))


def sweep_metrics(sweep: xr.Dataset, threshold: float = 0.5) -> xr.Dataset:
    """``metrics.compute_metrics`` of a combined sweep dataset (with ``status``), NaN where a run did not complete.

    For a combined dataset in hand (``Collection.combined()``, ``folder.open_sweep_folder``);
    ``Collection.metrics`` gives the same from the folders' metrics caches.
    """
    whole_series = {dim: -1 for dim in ("time", "cell_time") if dim in sweep.dims}  # d/dt needs >= 2 per chunk
    values = metrics.compute_metrics(sweep.chunk(whole_series), threshold).compute()
    dims = sweep["status"].dims
    units = {d: sweep.attrs[f"param_{d}_units"] for d in dims if f"param_{d}_units" in sweep.attrs}
    return on_points(values, sweep.assign_attrs(name=sweep.attrs.get("name", "sweep")), units)


def _time_dim(da: xr.DataArray) -> str:
    return "time" if "time" in da.dims else "cell_time"


def _check(metrics_ds: xr.Dataset, metric: str, *dims) -> xr.DataArray:
    if metric not in metrics_ds or metric in STATUS_VARIABLES:
        names = sorted(k for k in metrics_ds.data_vars if k not in STATUS_VARIABLES)
        raise ValueError(f"unknown metric '{metric}'; expected one of: {', '.join(names)}")
    for dim in dims:
        if dim is not None and dim not in metrics_ds["status"].dims:
            raise ValueError(
                f"'{dim}' is not a sweep dimension; the sweep has: {', '.join(metrics_ds['status'].dims) or 'none'}"
            )
    return metrics_ds[metric]


def _spread(da: xr.DataArray, replicate: str) -> xr.Dataset:
    """value, and its mean, std (ddof 1) and n over the replicate dim (mean = value, std NaN without one)."""
    # a points design's coordinate may bear one of these names (an [explore] search's probe 'value')
    da = da.drop_vars([c for c in ("value", "mean", "std", "n") if c in da.coords and c not in da.dims])
    if replicate not in da.dims:
        return xr.Dataset({"value": da, "mean": da, "std": xr.full_like(da, np.nan), "n": da.notnull().astype(int)})
    stats = replicate_stats(da, replicate)
    return xr.Dataset({"value": da, "mean": stats["mean"], "std": stats["std"], "n": stats["n"]})


def metric_vs_parameter_values(
    metrics_ds: xr.Dataset,
    metric: str,
    x: str,
    hue: str | None = None,
    time: float | None = None,
    replicate: str = SEED,
    select: dict | None = None,
) -> xr.Dataset:
    """The metric at ``time`` (default: the last) against sweep dim ``x``, per ``hue`` label, over replicates."""
    da = _check(metrics_ds, metric, x, hue)
    tdim = _time_dim(da)
    t = nearest_time(da, time if time is not None else float(da[tdim].values[-1]), tdim)
    da, fixed = fix_dims(da, metrics_ds["status"].dims, (x, hue, replicate), select)
    values = _spread(da.sel({tdim: t}, drop=True), replicate).transpose(x, ...)
    return values.assign_attrs(
        metric=metric,
        long_name=metrics_ds[metric].attrs.get("long_name", metric),
        units=metrics_ds[metric].attrs.get("units", ""),
        time=t,
        fixed=parameter_text(fixed),
        name=metrics_ds.attrs.get("name", ""),
    )


def _positions(coord: xr.DataArray) -> tuple[np.ndarray, bool]:
    """Where to draw each label along the axis, and whether the axis is logarithmic."""
    values = coord.values
    if values.dtype.kind not in "iuf":
        return np.arange(values.size, dtype=float), False
    values = values.astype(float)
    log = values.size > 1 and (values > 0).all() and values.max() / values.min() >= LOG_SPAN
    return values, bool(log)


def _dodge(xs: np.ndarray, i: int, n: int, log: bool) -> np.ndarray:
    """Line ``i`` of ``n`` shifted sideways by up to 2 % of the axis, so error bars at one x do not hide each other."""
    shift = 0.02 * (i - (n - 1) / 2)
    if log:
        return xs * (xs.max() / xs.min()) ** shift
    return xs + shift * (np.ptp(xs) or 1.0)


def _hue_labels(ds: xr.Dataset | xr.DataArray, hue: str | None) -> list:
    return [None] if hue is None else list(ds[hue].values)


def _styles(n: int) -> list[tuple]:
    """(colour, line style) per label: ordered colours (viridis without its palest yellow), so neighbouring
    labels look neighbouring, and cycling dashes, so that lines lying on top of each other stay visible."""
    colours = colormaps["viridis"](np.linspace(0.0, 0.85, max(n, 1)))
    return [(c, LINESTYLES[i % len(LINESTYLES)]) for i, c in enumerate(colours)]


VESSEL_METRICS = ("vessel_area", "vessel_area_growth", "vessel_length", "branch_points", "vessel_segments")


def _threshold(metrics_ds: xr.Dataset) -> str:
    """The vessel threshold the metrics used, from vessel_area's long name ('vessel area (f < 0.5)')."""
    match = re.search(r"f < ([0-9.eE+-]+)", metrics_ds["vessel_area"].attrs.get("long_name", ""))
    return match.group(1) if match else "0.5"


def no_vessels(metrics_ds: xr.Dataset, metric: str, area: xr.Dataset | None) -> bool:
    """Whether ``metric`` is a vessel metric and the vessel area is zero in every run and time shown
    (``area``: the vessel_area values of the same selection): f never fell below the threshold."""
    if metric not in VESSEL_METRICS or area is None:
        return False
    v = area["value"].values
    finite = np.isfinite(v)
    return bool(finite.any()) and bool((v[finite] == 0).all())


def _no_vessel_note(ax, metrics_ds: xr.Dataset, metric: str, area: xr.Dataset | None) -> None:
    """Say why a vessel metric is a flat zero, on a readable axis (not matplotlib's ±0.04 around 0)."""
    if not no_vessels(metrics_ds, metric, area):
        return
    ax.set_ylim(-0.05, 1.0)
    ax.text(
        0.5,
        0.55,
        f"no vessels (f never below {_threshold(metrics_ds)})",
        transform=ax.transAxes,
        ha="center",
        va="center",
        fontsize=11,
        color="#b00020",
    )


def _metric_label(values: xr.Dataset) -> str:
    """The y label: the metric's name in words with its units (its long name goes in the title)."""
    return units_label(values.attrs["metric"].replace("_", " "), values.attrs)


def _band(ax, x, mean, std, colour, label, linestyle: str = "-") -> None:
    """Mean as a line, mean ± 1 s.d. as a translucent band (a curve over time: a band reads better than bars)."""
    ax.plot(x, mean, color=colour, label=label, linewidth=1.5, linestyle=linestyle)
    if np.isfinite(std).any():
        ax.fill_between(x, mean - std, mean + std, color=colour, alpha=0.2, linewidth=0)


def _spread_text(values: xr.Dataset) -> str:
    n = int(values["n"].max()) if values["n"].size else 0
    return f"mean ± 1 s.d. over up to {n} replicates (dots: single runs)" if n > 1 else "one run per point"


def metric_vs_parameter(
    metrics_ds: xr.Dataset,
    metric: str,
    x: str,
    hue: str | None = None,
    time: float | None = None,
    replicate: str = SEED,
    select: dict | None = None,
) -> Figure:
    """A metric against a swept parameter, one line per ``hue`` label: mean ± 1 s.d. of the replicates as
    error bars (a band between a few discrete sweep points hides where a replicate is missing), each run a dot."""
    values = metric_vs_parameter_values(metrics_ds, metric, x, hue, time, replicate, select)
    xs, log = _positions(values[x])
    fig = new_figure(6.4, 4.4)
    ax = fig.subplots()
    labels = _hue_labels(values, hue)
    for i, ((colour, dashes), label) in enumerate(zip(_styles(len(labels)), labels)):
        sel = values if label is None else values.sel({hue: label})
        xs_i = _dodge(xs, i, len(labels), log)
        ax.errorbar(
            xs_i,
            sel["mean"].values,
            yerr=sel["std"].values,
            color=colour,
            linestyle=dashes,
            marker="o",
            capsize=4,
            linewidth=1.5,
            label=None if label is None else f"{hue} = {fmt(label)}",
        )
        dots = sel["value"].transpose(x, ...).values.reshape(xs.size, -1)
        ax.plot(
            np.repeat(xs_i[:, None], dots.shape[1], axis=1), dots, linestyle="none", marker=".", color=colour, alpha=0.6
        )
    if log:
        ax.set_xscale("log")
    ax.set_xticks(xs, [fmt(v) for v in values[x].values])
    ax.set_xlabel(coord_label(metrics_ds, x))
    ax.set_ylabel(_metric_label(values))
    ax.grid(alpha=0.3)
    if hue is not None:
        ax.legend(fontsize=8)
    held = f"; {values.attrs['fixed']}" if values.attrs["fixed"] else ""
    ax.set_title(f"{values.attrs['long_name']} at t = {fmt(values.attrs['time'])}\n{_spread_text(values)}", fontsize=8)
    area = (
        metric_vs_parameter_values(metrics_ds, "vessel_area", x, hue, time, replicate, select)
        if "vessel_area" in metrics_ds
        else None
    )
    _no_vessel_note(ax, metrics_ds, metric, area)
    suptitle(fig, f"{metric} vs {x} - {values.attrs['name']}{held}", fontsize=10)
    return fig


def metric_over_time_values(
    metrics_ds: xr.Dataset, metric: str, hue: str | None = None, replicate: str = SEED, select: dict | None = None
) -> xr.Dataset:
    """The metric over time per ``hue`` label: values, mean, std and n over the replicates."""
    da = _check(metrics_ds, metric, hue)
    da, fixed = fix_dims(da, metrics_ds["status"].dims, (hue, replicate), select)
    values = _spread(da, replicate).transpose(_time_dim(da), ...)
    return values.assign_attrs(
        metric=metric,
        long_name=metrics_ds[metric].attrs.get("long_name", metric),
        units=metrics_ds[metric].attrs.get("units", ""),
        fixed=parameter_text(fixed),
        name=metrics_ds.attrs.get("name", ""),
    )


def metric_over_time(
    metrics_ds: xr.Dataset, metric: str, hue: str | None = None, replicate: str = SEED, select: dict | None = None
) -> Figure:
    """A metric over time, one colour per ``hue`` label (ordered colours), replicates as a band."""
    values = metric_over_time_values(metrics_ds, metric, hue, replicate, select)
    tdim = _time_dim(values["value"])
    fig = new_figure(6.4, 4.4)
    ax = fig.subplots()
    labels = _hue_labels(values, hue)
    t = values[tdim].values
    for (colour, dashes), label in zip(_styles(len(labels)), labels):
        sel = values if label is None else values.sel({hue: label})
        _band(
            ax,
            t,
            sel["mean"].values,
            sel["std"].values,
            colour,
            None if label is None else f"{hue} = {fmt(label)}",
            dashes,
        )
    ax.set_xlabel(coord_label(metrics_ds, tdim))
    ax.set_ylabel(_metric_label(values))
    ax.grid(alpha=0.3)
    if hue is not None:
        ax.legend(fontsize=8)
    held = f"; {values.attrs['fixed']}" if values.attrs["fixed"] else ""
    ax.set_title(f"{values.attrs['long_name']}\n{_spread_text(values).replace(' (dots: single runs)', '')}", fontsize=8)
    area = (
        metric_over_time_values(metrics_ds, "vessel_area", hue, replicate, select)
        if "vessel_area" in metrics_ds
        else None
    )
    _no_vessel_note(ax, metrics_ds, metric, area)
    suptitle(
        fig, f"{metric} over time" + (f" by {hue}" if hue else "") + f" - {values.attrs['name']}{held}", fontsize=10
    )
    return fig
