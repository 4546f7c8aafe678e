"""``angio-sweep sensitivity``: the sensitivity indices of a finished sampling design, table and charts."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..analysis import sensitivity
from ..analysis.selection import parse_selections
from ..analysis.sensitivity import DEFAULT_METRICS
from ..plotting.sensitivity import chart_sensitivity
from ..sweep.folder import ANALYSIS_DIR, FIGURES_DIR
from .common import EXIT_OK, InputError, writes_into


def add_arguments(parser: argparse.ArgumentParser) -> None:

    parser.add_argument("target", type=Path, metavar="DIR", help="the results folder of a morris or sobol design")
    parser.add_argument(
        "--metric",
        dest="metrics",
        action="extend",
        nargs="+",
        metavar="NAME",
        help=f"metrics or per-snapshot run variables (default: {', '.join(DEFAULT_METRICS)})",
    )
    parser.add_argument(
        "--time",
        dest="times",
        type=float,
        action="extend",
        nargs="+",
        metavar="T",
        help="saved times at which to take them (default: the last saved time)",
    )
    parser.add_argument(
        "--resamples",
        type=int,
        default=1000,
        metavar="N",
        help="bootstrap resamples of the confidence intervals (default 1000)",
    )
    parser.add_argument(
        "--partial",
        action="store_true",
        help="Morris: use the trajectories whose runs all completed (a design still running, or "
        "with failed runs); the table and charts say how many",
    )
    parser.add_argument(
        "--sel",
        dest="selections",
        action="append",
        default=[],
        metavar="DIM=LABEL",
        help="take one label of a run variable's dims besides time, e.g. --metric position --sel cell=0 "
        "--sel axis=x (repeatable; the design's samples are never selected: the indices need all of them)",
    )


def command(args: argparse.Namespace) -> int:

    try:
        with writes_into(args.target / ANALYSIS_DIR, "the metrics cache"):
            table = sensitivity.analyse(
                args.target,
                metrics=args.metrics or sensitivity.DEFAULT_METRICS,
                times=args.times,
                num_resamples=args.resamples,
                partial=args.partial,
                selections=parse_selections(args.selections),
            )
    except (FileNotFoundError, ValueError) as err:
        raise InputError(str(err)) from None
    with writes_into(args.target / ANALYSIS_DIR, "the sensitivity table"):
        path = sensitivity.write(table, args.target)
    with writes_into(args.target / FIGURES_DIR, "the charts"):
        charts = chart_sensitivity(table, args.target / FIGURES_DIR)
    key, conf = ("mu_star", "mu_star_conf") if table.attrs["design"] == "morris" else ("ST", "ST_conf")
    chosen = f" at {table.attrs['selection']}" if table.attrs.get("selection") else ""
    print(f"{args.target}/: {table.attrs['design']} design, {table.sizes['sample']} samples{chosen} -> {path}")
    for metric in table["metric"].values.tolist():
        for t in table["time"].values.tolist():
            sel = table.sel(metric=metric, time=t)
            if not np.isfinite(sel[key].values).any():
                print(
                    f"  {metric} at t = {t:g}: no indices ({int(sel['n_failed'])} runs without a value"
                    + (")" if args.partial else "; --partial uses the complete trajectories)")
                )
                continue
            order = np.argsort(-sel[key].values)
            ranked = ", ".join(
                f"{sel['parameter'].values[i]} {sel[key].values[i]:.3g} +- {sel[conf].values[i]:.2g}" for i in order
            )
            used = (
                f" ({int(sel['n_trajectories'])} of {table.attrs['samples']} trajectories)"
                if int(sel["n_failed"])
                else ""
            )
            print(f"  {metric} at t = {t:g}, by {key}{used}: {ranked}")
    for chart in charts:
        print(f"  {chart}")
    return EXIT_OK
