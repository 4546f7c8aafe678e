"""Charts of sensitivity indices (``analysis.sensitivity``): Morris mu*-sigma, Sobol S1/ST bars with their CIs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..sweep.integrity import safe_name
from ._common import new_figure, save


def _title(table: xr.Dataset, metric: str, t: float) -> str:
    """'<metric> at t = <t> - <experiment>: <design> design, <size>' and the intervals' line; the design is
    left out when the experiment's name says it."""
    n = table.sizes.get("sample", 0)
    size = f"{n} samples"
    if "n_trajectories" in table:
        used = int(table["n_trajectories"].sel(metric=metric).sel(time=t, method="nearest"))
        size = (
            f"{used} trajectories, {n} samples"
            if used == table.attrs["samples"]
            else f"{used} of {table.attrs['samples']} trajectories (complete ones only)"
        )
    experiment, design = str(table.attrs["experiment"]), str(table.attrs["design"])
    named = "" if design.lower() in experiment.lower() else f"{design.capitalize()} design, "  # else said twice
    return (
        f"{metric} at t = {t:g} - {experiment}: {named}{size}\n"
        f"bars: {100 * table.attrs['conf_level']:g} % bootstrap intervals ({table.attrs['num_resamples']} "
        f"resamples)"
    )


def morris_figure(table: xr.Dataset, metric: str, t: float):
    """Left: the parameters ranked by mu* with its interval, sigma beside it (every label legible however close
    the values). Right: mu* against sigma, a point per parameter: far right matters, high up interacts or is
    non-linear."""
    sel = table.sel(metric=metric).sel(time=t, method="nearest")
    fig = new_figure(10.5, 4.8)
    bars, ax = fig.subplots(1, 2, width_ratios=[1, 1.3])
    mu_star, conf, sigma = sel["mu_star"].values, sel["mu_star_conf"].values, sel["sigma"].values
    names = [str(p) for p in sel["parameter"].values]
    order = np.argsort(np.nan_to_num(mu_star, nan=-np.inf))  # the largest at the top
    y = np.arange(len(names))
    bars.barh(y, mu_star[order], xerr=conf[order], capsize=3, color="tab:blue", alpha=0.8, label="mu* (95 % CI)")
    bars.plot(sigma[order], y, "D", color="tab:red", markersize=5, linestyle="none", label="sigma")
    bars.set_yticks(y, [names[i] for i in order])
    bars.set_xlim(left=0)
    bars.set_xlabel("mu* (mean |elementary effect|, per unit range)")
    bars.grid(alpha=0.3, axis="x")
    bars.legend(fontsize=8, loc="lower right")
    ax.errorbar(mu_star, sigma, xerr=conf, linestyle="none", marker="o", capsize=3)
    big = mu_star >= 0.05 * np.nanmax(mu_star) if np.isfinite(mu_star).any() else np.zeros(len(names), bool)
    for name, x, yy, show in zip(names, mu_star, sigma, big):
        if show:  # the small ones crowd the origin: the ranked bars name them
            ax.annotate(name, (x, yy), textcoords="offset points", xytext=(5, 4), fontsize=8)
    top = np.nanmax(np.concatenate([mu_star + conf, sigma])) if np.isfinite(mu_star).any() else 1.0
    ax.plot([0, top], [0, top], color="0.7", linewidth=0.8, label="sigma = mu*")
    ax.set_xlabel("mu* (mean |elementary effect|, per unit range)")
    ax.set_ylabel("sigma (spread of the effects)")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.suptitle(_title(table, metric, float(sel["time"])), fontsize=9)
    return fig


def sobol_figure(table: xr.Dataset, metric: str, t: float):
    """S1 and ST per parameter, with their intervals; ST - S1 is the part through interactions."""
    sel = table.sel(metric=metric).sel(time=t, method="nearest")
    names = [str(p) for p in sel["parameter"].values]
    x = np.arange(len(names))
    fig = new_figure(max(4.8, 0.9 * len(names) + 2.5), 4.4)
    ax = fig.subplots()
    ax.bar(x - 0.2, sel["S1"].values, 0.4, yerr=sel["S1_conf"].values, capsize=3, label="S1 (first order)")
    ax.bar(x + 0.2, sel["ST"].values, 0.4, yerr=sel["ST_conf"].values, capsize=3, label="ST (total)")
    ax.set_xticks(x, names)
    ax.set_ylabel("Sobol index")
    ax.axhline(0, color="0.5", linewidth=0.8)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    ax.set_title(_title(table, metric, float(sel["time"])), fontsize=8)
    return fig


def chart_sensitivity(table: xr.Dataset, out_dir) -> list[Path]:
    """One chart per metric and time with indices (a metric whose runs did not all complete is skipped)."""
    draw = morris_figure if table.attrs["design"] == "morris" else sobol_figure
    key = "mu_star" if table.attrs["design"] == "morris" else "ST"
    paths = []
    for metric in table["metric"].values.tolist():
        for t in table["time"].values.tolist():
            if not np.isfinite(table[key].sel(metric=metric, time=t).values).any():
                continue
            name = safe_name(f"sensitivity_{metric}_t{t:g}.png")  # the metric comes from a file: never a path
            paths.append(save(draw(table, metric, t), Path(out_dir) / name))
    return paths
