"""``angio-sweep ensemble``: ensemble statistics of a sweep's metrics over its replicates."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..analysis.ensemble import ensemble_table, format_table
from ..analysis.selection import left_dims_text, parse_selections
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
    parser.add_argument(
        "--sel",
        dest="selections",
        action="append",
        default=[],
        metavar="DIM=LABEL",
        help="take one label of a sweep dim before the statistics, e.g. --sel M=0 --sel vegf=tumour "
        "(repeatable; DIM may be the axis's key, params.M): every dim but the replicate dim and --by needs one",
    )


def command(args: argparse.Namespace) -> int:

    try:
        whole = load_collection(args.folder)
        collection = whole.select(parse_selections(args.selections))
    except (FileNotFoundError, ValueError) as err:
        raise InputError(str(err)) from None
    dims = collection.dims
    for dim in (args.replicate, args.by):
        if dim is not None and dim not in dims:
            raise InputError(f"{args.folder}: no sweep dim '{dim}'; it has: {', '.join(dims) or 'none'}")
    if args.reference is not None and args.by is None:
        raise InputError("--reference needs --by")
    left = [d for d in dims if d not in (args.replicate, args.by)]
    if left:
        coords = {d: collection.points[d].values for d in left}
        raise InputError(
            f"{args.folder}: the statistics are over '{args.replicate}'"
            + (f" for each label of '{args.by}'" if args.by else "")
            + f"; the sweep dim{'s' * (len(left) > 1)} {', '.join(repr(d) for d in left)} "
            + f"{'are' if len(left) > 1 else 'is'} left: select one label of each, e.g. "
            + left_dims_text(left, coords)
            + ("" if args.by else ", or compare along one with --by")
        )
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
    chosen = "".join(f", {d} = {collection.points[d].values.item()}" for d in whole.dims if d not in dims)
    print(
        f"{args.folder}: {whole.name}{chosen}, mean and standard error over '{args.replicate}' "
        f"(completed runs only; vessel: f < {args.threshold:g})"
    )
    print(format_table(table))
    return EXIT_OK
