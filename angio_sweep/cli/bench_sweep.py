"""``angio-sweep bench-sweep``: the sweep runner's benchmark (``bench.sweep``), its bad input an InputError."""

from __future__ import annotations

import argparse

from ..bench import sweep as bench_sweep
from .common import InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    bench_sweep.add_arguments(parser)


def command(args: argparse.Namespace) -> int:
    try:
        return bench_sweep.main(args)
    except ValueError as err:
        raise InputError(str(err)) from None
