"""``angio-sweep ensemble``: ensemble statistics of a sweep's metrics over its replicates."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..analysis.ensemble import ensemble_table, format_table
from ..plotting.collection import load_collection
from .common import EXIT_OK, InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folder", type=Path, metavar="FOLDER", help="a sweep's results folder with a replicate axis")
    parser.add_argument(
        "--metrics",
        nargs="+",
        default=["vessel_area", "vessel_length", "leading_x"],
        metavar="NAME",
        help="metrics (analysis.metrics.compute_metrics names); default: vessel_area vessel_length leading_x",
    )
    parser.add_argument(
        "--times",
        nargs="+",
        type=float,
        default=None,
        metavar="T",
        help="times (snapshots the runs have); default: the last field snapshot",
    )
    parser.add_argument("--by", default=None, metavar="DIM", help="the sweep dim to compare along (e.g. grid)")
    parser.add_argument(
        "--reference",
        default=None,
        metavar="LABEL",
        help="the label of --by the others are differenced against (e.g. 1000)",
    )
    parser.add_argument("--replicate", default="seed", metavar="DIM", help="the replicate dim (default: seed)")
    parser.add_argument("--threshold", type=float, default=0.5, help="vessel threshold: f < THRESHOLD (default 0.5)")


def command(args: argparse.Namespace) -> int:

    try:
        collection = load_collection(args.folder)
    except FileNotFoundError as err:
        raise InputError(str(err)) from None
    dims = collection.dims
    for dim in (args.replicate, args.by):
        if dim is not None and dim not in dims:
            raise InputError(f"{args.folder}: no sweep dim '{dim}'; it has: {', '.join(dims) or 'none'}")
    if args.reference is not None and args.by is None:
        raise InputError("--reference needs --by")
    values = collection.metrics(args.threshold)
    if args.reference is not None:
        labels = [str(v) for v in values[args.by].values.tolist()]
        if args.reference not in labels:
            raise InputError(f"--reference {args.reference}: not a label of '{args.by}' ({', '.join(labels)})")
        reference = values[args.by].values.tolist()[labels.index(args.reference)]
    else:
        reference = None
    times = args.times if args.times is not None else [float(values["time"].values[-1])]
    try:
        table = ensemble_table(values, args.metrics, times, by=args.by, reference=reference, replicate=args.replicate)
    except ValueError as err:
        raise InputError(str(err)) from None
    print(
        f"{args.folder}: {collection.name}, mean and standard error over '{args.replicate}' "
        f"(completed runs only; vessel: f < {args.threshold:g})"
    )
    print(format_table(table))
    return EXIT_OK
