"""The ``angio-sweep`` commands: one table, ``COMMANDS``, the only way a command is registered.

Each entry names the command, the module that implements it and its one-line
description (the ``--help`` text). The module is imported only when that
command is parsed or run: ``angio-sweep --help`` and ``--version`` import no
command module, and a command imports only its own (start-up time). A module
offers ``add_arguments(parser)`` and ``command(args) -> exit code`` (other names
where one module holds two commands: ``arguments`` and ``handler``).
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Command:
    """``angio-sweep <name>``: implemented by ``module``'s ``arguments(parser)`` and ``handler(args)``."""

    name: str
    module: str
    description: str
    arguments: str | None = "add_arguments"  # None: the command takes no arguments
    handler: str = "command"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        if self.arguments is not None:
            getattr(importlib.import_module(self.module), self.arguments)(parser)

    def load(self) -> Callable[[argparse.Namespace], int]:
        return getattr(importlib.import_module(self.module), self.handler)


COMMANDS: dict[str, Command] = {
    command.name: command
    for command in (
        Command(
            "run",
            "angio_sweep.cli.run",
            "Validate an experiment file, then run its runs (serially, on local dask processes or on a dask "
            "cluster) and write one netCDF file per run to results/<name>/<run id>.nc. Completed results are kept"
            " and skipped; failed ones are kept unless --retry-failed.",
        ),
        Command(
            "rerun",
            "angio_sweep.cli.rerun",
            "Run a result file's configuration again (its config_json: the whole RunConfig) and write the new "
            "result atomically to --out (default: rerun/ beside it; the original is never overwritten); says "
            "whether every data variable is bitwise the original's (timings excluded). Exit 1 if not.",
        ),
        Command(
            "validate",
            "angio_sweep.cli.validate",
            "Check an experiment file without running it: every run of its sweep is validated and all problems "
            "are reported; prints the axes, the number of runs and each run's resolved configuration (the first 3"
            " of a sweep unless --all).",
        ),
        Command(
            "plan",
            "angio_sweep.cli.plan",
            "Show what running an experiment file would do: the runs it expands to (count, axes and values), "
            "which already have results in the output folder, and an estimate of the cost (from earlier results "
            "there, else from a short timing run).",
        ),
        Command(
            "status",
            "angio_sweep.cli.status",
            "Show the state of a sweep's results folder: runs completed, failed (with their reasons), running "
            "(claimed by a live runner), missing and corrupt (a result file whose data does not read back: each "
            "file is read once, then answered from the run index while its size and mtime stay; --verify reads "
            "them all again), and files that belong to no run of the sweep.",
        ),
        Command(
            "bench-sweep",
            "angio_sweep.cli.bench_sweep",
            "Benchmark the sweep runner on the paper sweep (or a reduced copy: --grid, --t-end, --replicates, "
            "--subset): wall time serial vs local dask, overhead per run, numba caching, size on disk per run; a "
            "reduced run extrapolates to the full sweep and says how.",
        ),
        Command(
            "study",
            "angio_sweep.cli.run",
            "Run a file with a [study] section: the same as 'run' (its table goes to <DIR>/analysis/, its charts "
            "to <DIR>/figures/); with --charts-only, redraw the charts from the existing table.",
            arguments="study_arguments",
            handler="study",
        ),
        Command(
            "sensitivity",
            "angio_sweep.cli.sensitivity",
            "Sensitivity indices of a finished sampling design (Morris mu* and sigma, or Sobol S1 and ST, with bootstrap "
            "confidence intervals) for each metric: a table in <DIR>/analysis/sensitivity.nc, charts in "
            "<DIR>/figures/, and the parameters ranked.",
        ),
        Command(
            "bench",
            "angio_sweep.bench.model",
            "Benchmark the simulator: the tumour scene to t = 30 with this project's stepper beside py-pde's "
            "explicit Euler (extrapolated from a short run), compile times, second-run overhead, the M = 0 model;"
            " or (--reductions T) the time and error of each reduction.",
        ),
        Command(
            "bench-scale",
            "angio_sweep.bench.scale",
            "Benchmark the orchestration on a design of thousands of tiny runs (--runs, default 5000): runner "
            "overhead per run, serial run, re-run, status and open_sweep (time and memory), each beside its goal "
            "and beside the code path without the run index.",
        ),
        Command(
            "bench-probe",
            "angio_sweep.bench.probe",
            "Benchmark opening files first in a separate process: status, run resume and run --verify of a sweep "
            "of tiny runs (--runs, default 12), with its index and without, the probe on and off in the same run, "
            "and the ratio; the probe process's start and its cost per file.",
        ),
        Command(
            "bench-estimate",
            "angio_sweep.bench.estimates",
            "Benchmark the cost estimates: for each experiment file (default: the quick study, and the paper sweep "
            "to t = 1) the estimate per cost class beside the CPU time its runs took, and the ratio.",
        ),
        Command(
            "costs",
            "angio_sweep.analysis.costs",
            "What finished results folders cost: wall time from the run log, the runs' compute and CPU time, "
            "and the runner's overhead per run.",
        ),
        Command(
            "thresholds",
            "angio_sweep.analysis.thresholds",
            "The thresholds found by [explore] folders, with the bracket and the band in which single "
            "replicates disagree (a search still running: its bracket so far).",
        ),
        Command(
            "divergence",
            "angio_sweep.analysis.divergence",
            "How fast two nearly identical runs of a scene separate: the base run beside variants that differ in "
            "one thing (a coordinate moved by 1e-9, dt / 2, another grid or seed), the cells' distance, its "
            "growth rate and the field's difference.",
        ),
        Command(
            "bench-startup",
            "angio_sweep.bench.startup",
            "Benchmark the command line's start-up: --help, --version, params and validate (or --command ...), "
            "each in fresh processes, best of N beside the interpreter alone.",
        ),
        Command(
            "claims",
            "angio_sweep.analysis.claims",
            "Measure the paper's qualitative claims on its scenes at each grid and print which hold, with the numbers.",
        ),
        Command(
            "plot",
            "angio_sweep.cli.plot",
            "Draw the figures of result folders into <DIR>/figures/: the paper's figure set, faceted comparisons,"
            " metric plots, animations (failed runs are marked).",
        ),
        Command(
            "report",
            "angio_sweep.cli.report",
            "Write DIR/report.html, one self-contained page (no network; figures embedded) of a results folder: "
            "its axes, each run's state with the failures' reasons, the figures of 'plot', the metrics of each "
            "run, the sensitivity, explore or study tables where the folder has them, and the provenance.",
        ),
        Command(
            "suggest",
            "angio_sweep.cli.suggest",
            "The cheapest grid, dt and method that meet an accuracy, from work-precision results: the total error"
            " against each study's reference, plus that reference's own error where the study measured it (its dt"
            " check and its spatial estimate), so that no run is credited with an error below its reference's.",
        ),
        Command(
            "ship-table",
            "angio_sweep.cli.ship_table",
            "Write a finished work-precision study's table (FOLDER/analysis/workprecision.nc) as a shipped "
            "reference table: NAME.csv and NAME.json with its provenance (study, commit, dates, reference grid, dt,"
            " method and order), by default into the package's data/reference/, which suggest uses when there are"
            " no study results.",
        ),
        Command(
            "goals",
            "angio_sweep.cli.goals",
            "Print each accuracy and cost goal of the tumour scene (mu = 10 and mu = 100, t = 10 and 30) as met or "
            "missed, from work-precision study folders: each run's spatial error plus its time error and the "
            "references' own errors, against the bound, and its compute time against the cost goal.",
        ),
        Command(
            "params",
            "angio_sweep.cli.listing",
            "List the model parameters (Table 1 and ours) with default, unit, range and meaning.",
            arguments=None,
            handler="params",
        ),
        Command(
            "scenes",
            "angio_sweep.cli.listing",
            "List the built-in scenes (the paper's section 4) that experiment files can start from.",
            arguments=None,
            handler="scenes",
        ),
        Command(
            "show",
            "angio_sweep.cli.show",
            "Print the contents of a result file (variables, coordinates) and its run status.",
        ),
        Command(
            "ensemble",
            "angio_sweep.cli.ensemble",
            "Print ensemble statistics of a sweep's metrics over its replicates (seeds): mean, standard error and"
            " n per label of --by and time, and with --reference each label's difference from the reference's "
            "mean with its unpaired and paired (same seed) standard errors. Only completed runs count.",
        ),
    )
}
