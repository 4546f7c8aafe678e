"""``angio-sweep rerun``: run a result file's configuration again and compare the new result bitwise."""

from __future__ import annotations

import argparse
import errno
import os
import sys
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from .._version import __version__ as version
from ..config.schema import RunConfig
from ..sweep.compute import compute_run
from ..sweep.progress import run_display
from ..sweep.provenance import experiment_text_problem, git_info
from ..sweep.runfile import read_run, write_run
from .common import EXIT_OK, EXIT_RUN_FAILED, InputError

TIMING_VARIABLES = ("elapsed", "elapsed_cpu")  # clock readings: differ between any two runs


RERUN_KEPT_ATTRS = (
    "experiment_name",
    "experiment_file_path",
    "experiment_file_text",
    "experiment_file_sha256",
    "experiment_file_bytes",
    "experiment_file_text_truncated",
    "run_id",
    "sweep_dims",
    "overrides",
    "command_line_axes",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="RESULT.nc", help="a result file written by 'angio-sweep run'")
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR|FILE.nc",
        help="where to write the new result: a file, or a folder (then <folder>/<file name>); "
        "default: rerun/<file name> beside the original, which is never overwritten",
    )
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")


def differing_variables(a, b, exclude=TIMING_VARIABLES) -> list[str]:
    """Names of the data variables and coordinates that are not bitwise equal in ``a`` and ``b`` (NaN == NaN)."""
    out = []
    for name in sorted(set(a.variables) | set(b.variables)):
        if name in exclude:
            continue
        if name not in a.variables or name not in b.variables:
            out.append(name)
            continue
        x, y = a[name].values, b[name].values
        if x.shape != y.shape or x.dtype != y.dtype:
            out.append(name)
        elif x.dtype.kind in "fc":
            if x.tobytes() != y.tobytes() and not np.array_equal(x, y, equal_nan=True):
                out.append(name)
        elif not np.array_equal(x, y):
            out.append(name)
    return out


def command(args: argparse.Namespace) -> int:
    try:
        original = read_run(args.file)
    except (OSError, ValueError) as err:
        raise InputError(f"{args.file}: cannot read result file: {err}") from None
    if "config_json" not in original.attrs:
        raise InputError(f"{args.file}: has no config_json attribute: not a run file written by angio-sweep")
    if problem := experiment_text_problem(original.attrs):
        raise InputError(f"{args.file}: {problem}; not run again")
    try:
        config = RunConfig.model_validate_json(original.attrs["config_json"])
    except ValidationError as err:
        raise InputError(
            f"{args.file}: its configuration does not validate in angio_sweep {version} (written by "
            f"{original.attrs.get('angio_sweep_version', 'an unknown version')}): "
            f"{err.errors()[0].get('msg', err)}"
        ) from None
    dest = args.out if args.out is not None else args.file.parent / "rerun" / args.file.name
    if dest.suffix != ".nc" or dest.is_dir():
        dest = dest / args.file.name
    if dest.resolve() == args.file.resolve():
        raise InputError(f"{dest}: is the original result file; choose another --out")
    if dest.exists():
        raise InputError(f"{dest}: exists; remove it or choose another --out")
    try:  # before computing: a --out that is a file, or on a read-only mount, fails at once
        dest.parent.mkdir(parents=True, exist_ok=True)
        if not os.access(dest.parent, os.W_OK | os.X_OK):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(dest.parent))
    except OSError as err:
        raise InputError(
            f"{dest.parent}: cannot write the new result there ({err.strerror or err}); choose another --out"
        ) from None
    attrs = {k: original.attrs[k] for k in original.attrs if k in RERUN_KEPT_ATTRS or k.startswith("sweep_")}
    attrs.update(
        {
            "angio_sweep_version": version,
            **git_info(),
            "rerun_of": str(args.file.resolve()),
            "rerun_of_started": str(original.attrs.get("started", "")),
        }
    )
    if not args.quiet:
        print(f"rerun {args.file} (run {original.attrs.get('run_id', '?')}, {config.time.steps} steps) -> {dest}")
    callback, close = (
        run_display(config, sys.stdout, original.attrs.get("run_id", "")) if not args.quiet else (None, lambda: None)
    )
    try:
        ds = compute_run(config, attrs, callback)
    finally:
        close()
    try:
        write_run(ds, dest)  # atomic: a failed write leaves no partial file
    except OSError as err:
        raise InputError(f"{dest.parent}: cannot write the new result ({err.strerror or err})") from None
    differ = differing_variables(original, read_run(dest))  # as stored: both read back the same way
    if not args.quiet:
        print(
            f"{dest}: {ds.attrs['status']} in {ds.attrs['wall_time']:.2f} s; "
            + (
                "every data variable bitwise equal to the original's (timings excluded)"
                if not differ
                else f"differs from the original in {', '.join(differ)}"
            )
        )
        written_by = original.attrs.get("angio_sweep_version")
        if differ and written_by and written_by != version:
            print(f"  (the original was written by angio_sweep {written_by}, this is {version})")
    return EXIT_RUN_FAILED if differ else EXIT_OK
