"""What the command modules share: exit codes, input errors, the arguments of experiment files and folders."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator
from pathlib import Path

EXIT_OK, EXIT_RUN_FAILED, EXIT_INVALID = 0, 1, 2


class InputError(Exception):
    """Invalid user input that is not a configuration (e.g. an unreadable result file)."""


@contextlib.contextmanager
def writes_into(folder, what: str) -> Iterator[None]:
    """A write that fails (a full disk, a read-only or unwritable folder, --out a file): one line naming the
    folder, exit 2 (``InputError``). The writers are atomic, so no partial file is left and the files
    written before are intact. A closed pipe, or a missing file to read, is not a failed write: it passes."""
    try:
        yield
    except (BrokenPipeError, FileNotFoundError):  # a closed pipe; a file to read that is not there
        raise
    except OSError as err:
        from ..sweep.atomic import ResultsWriteError  # only on a failed write

        if isinstance(err, ResultsWriteError):
            cause = err.reason
        else:  # the path that failed (the folder of an atomic write's temporary), else the folder named
            where = Path(err.filename) if isinstance(err.filename, str) and err.filename else Path(folder)
            if ".tmp-" in where.name:
                where = where.parent
            cause = f"cannot write {what} in {where}: {err.strerror or err}"
        raise InputError(f"{cause} (the files written before are intact)") from None


def experiment_file_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE", help="experiment file (TOML), e.g. experiments/quick.toml")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        dest="overrides",
        metavar="KEY=VALUE",
        help="override a key of the file, e.g. --set params.mu=100 --set grid.shape=[128,128] "
        "(VALUE is a TOML value; checked like the file; recorded in each result; new run ids; "
        "results in a folder of their own, results/<name>+<overrides>/)",
    )
    parser.add_argument(
        "--sweep",
        action="append",
        default=[],
        dest="sweeps",
        metavar="KEY=V1,V2,...",
        help="add an axis of the sweep, e.g. --sweep params.mu=1,10,100 --sweep params.M=0,1 (each a "
        "product axis after the file's own; values are TOML values separated by commas; checked "
        "like the file; recorded like --set; results in their own folder, as with --set)",
    )


def run_arguments(parser: argparse.ArgumentParser) -> None:
    experiment_file_arguments(parser)
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output folder (default: results/<experiment name>/, or results/<name>+<overrides>/ with --set or --sweep)",
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="local dask worker processes (default: all cores; serial when one run is left)",
    )
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="run on an existing dask.distributed cluster, e.g. tcp://10.0.0.5:8786"
    )
    where.add_argument("--serial", action="store_true", help="run in this process, one run after the other")
    parser.add_argument(
        "--threads",
        type=int,
        metavar="N",
        help="numba threads for each run (the CG solve of very large grids uses them; default: all "
        "cores serially, cores / workers on local dask). Give 1 to each of several runners "
        "sharing one machine: oversubscribed threads slow a run many times over",
    )
    parser.add_argument(
        "--retry-failed",
        action="store_true",
        help="run again the runs whose result is 'failed' (by default a failure is a kept result)",
    )
    parser.add_argument("--overwrite", action="store_true", help="run everything again, even completed results")
    parser.add_argument(
        "--verify",
        action="store_true",
        help="read every existing result back whole before deciding what to run, as 'status --verify' does: "
        "a file damaged since it was indexed (its size and mtime unchanged) is computed again",
    )
    parser.add_argument(
        "--claim-timeout",
        type=float,
        default=600.0,
        metavar="SECONDS",
        help="a claim whose runner shows no heartbeat for this long is stale and taken over "
        "(finite, >= 4; default: 600)",
    )
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    parser.add_argument(
        "--no-dashboard",
        action="store_true",
        help="start a local dask cluster without its dashboard (by default on a free port of 127.0.0.1)",
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="show what would run ('angio-sweep plan'); write nothing"
    )


def folder_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "target",
        type=Path,
        metavar="DIR|FILE",
        help="a results folder written by 'angio-sweep run', or the experiment file",
    )
    parser.add_argument("--out", type=Path, metavar="DIR", help="with FILE: its output folder, if not the default")


def not_a_result_file(path: Path) -> None:
    """A result file (netCDF / HDF5) given where an experiment file belongs: say what to do with it."""
    if not path.is_file():  # a FIFO would block the open: load_experiment refuses what is not a regular file
        return
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except OSError:
        return  # load_experiment says why
    if path.suffix == ".nc" or magic[:3] == b"CDF" or magic == b"\x89HDF":
        raise InputError(
            f"{path}: this is a result file, not an experiment file; "
            f"use 'angio-sweep rerun {path}' to run it again, 'angio-sweep show {path}' to see it"
        )
