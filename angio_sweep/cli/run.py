"""``angio-sweep run`` and ``study``: run an experiment file's runs (a study's also get its table and charts)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..analysis import study_tables
from ..analysis.scalars import run_values
from ..analysis.workprecision import TOTAL_NAME
from ..plotting.studies import study_charts
from ..sweep.atomic import ResultsWriteError
from ..sweep.backends import BackendError
from ..sweep.experiment import load_experiment
from ..sweep.explore import explore
from ..sweep.locks import timeout_problem
from ..sweep.runner import SweepOptions, run_sweep
from . import plan as plan_command
from .common import EXIT_OK, EXIT_RUN_FAILED, InputError, not_a_result_file, run_arguments, writes_into

add_arguments = run_arguments


def command(args: argparse.Namespace) -> int:

    not_a_result_file(args.file)
    if getattr(args, "dry_run", False):
        args.no_timing, args.runs = False, False
        return plan_command.command(args)
    experiment = load_experiment(args.file, args.overrides, args.sweeps)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: expected an integer >= 1, got {args.workers}")
    if args.threads is not None and args.threads < 1:
        raise InputError(f"--threads: expected an integer >= 1, got {args.threads}")
    if problem := timeout_problem(args.claim_timeout):
        raise InputError(problem)
    mode = "serial" if args.serial else "scheduler" if args.scheduler else "local" if args.workers else "auto"
    options = SweepOptions(
        out_dir=args.out,
        mode=mode,
        workers=args.workers,
        scheduler=args.scheduler,
        threads=args.threads,
        retry_failed=args.retry_failed,
        overwrite=args.overwrite,
        verify=args.verify,
        stale_after=args.claim_timeout,
        quiet=args.quiet,
        dashboard=not getattr(args, "no_dashboard", False),
    )
    if experiment.explore is not None:
        return _explore(experiment, options, args.quiet)
    try:
        result = run_sweep(experiment, options)
    except BackendError as err:
        raise InputError(str(err)) from None
    except BrokenPipeError:
        raise
    except OSError as err:  # an unwritable --out, a full disk: one line naming the folder, exit 2
        raise InputError(str(err) if isinstance(err, ResultsWriteError) else f"cannot write results: {err}") from None
    if not args.quiet:
        _print_run_summary(result)
    if experiment.study is None:
        return EXIT_RUN_FAILED if result.failed else EXIT_OK
    _analyse_study(experiment.study, result.folder, quiet=args.quiet)
    # in a study a failed run is a measurement (where a method blows up); only a run with no result is a failure
    return EXIT_RUN_FAILED if any(o.status == "error" for o in result.outcomes) else EXIT_OK


def _explore(experiment, options, quiet: bool) -> int:
    """An [explore] file: rounds of probes through the runner until every search has converged or stopped."""
    search = experiment.explore

    def values_of(folder, run_id):
        values = run_values(folder, run_id, [search.metric], [search.time])
        return None if values is None else float(values[0, 0])

    try:
        with writes_into(experiment.output_dir(options.out_dir), "the search's results"):
            table, path = explore(experiment, options, run_sweep, values_of)
    except BackendError as err:
        raise InputError(str(err)) from None
    except ValueError as err:  # an unknown metric or time, found at the first probe
        raise InputError(f"{experiment.path}: 'explore': {err}") from None
    if not quiet:
        print(
            f"{experiment.name}: {search.key} where {search.metric} at t = {search.time:g} crosses "
            f"{search.level:g} -> {path}"
        )
        for i, label in enumerate(table["search"].values.tolist()):
            row = table.isel(search=i)
            where = f"{search.over_key} = {label}: " if search.over_key else ""
            if str(row["outcome"].values) == "converged":
                print(
                    f"  {where}{float(row['threshold']):.4g} (bracket [{float(row['low']):.4g}, "
                    f"{float(row['high']):.4g}], {int(row['probes'])} probes)"
                )
            else:
                print(
                    f"  {where}{row['outcome'].values} (bracket [{float(row['low']):.4g}, {float(row['high']):.4g}],"
                    f" {int(row['probes'])} probes)"
                )
    outcomes = table["outcome"].values.tolist()
    if "no crossing" in outcomes or "failed runs" in outcomes:  # no threshold found: not a success
        if "no crossing" in outcomes:
            print(
                f"{experiment.path}: 'explore.bracket': {search.metric} at t = {search.time:g} is on one side "
                f"of {search.level:g} at both ends of {outcomes.count('no crossing')} search(es): widen the "
                f"bracket or change the level",
                file=sys.stderr,
            )
        return EXIT_RUN_FAILED
    return EXIT_OK


def _analyse_study(study, folder: Path, quiet: bool = False, charts_only: bool = False) -> None:
    """A study's table (built from its runs, or read back with ``charts_only``) and charts, in the folder."""
    try:
        table = study_tables.read(study, folder) if charts_only else study_tables.tabulate(study, folder)[0]
    except (FileNotFoundError, ValueError) as err:  # ValueError: a table of another format
        raise InputError(str(err)) from None
    paths = study_charts(study, table, folder)
    if quiet:
        return
    print(
        f"{study.name}: table {study_tables.table_path(study, folder)}, {len(paths)} chart"
        f"{'s' if len(paths) != 1 else ''}:"
    )
    for path in paths:
        print(f"  {path}")
    if study.kind == "work-precision":
        print(f"  total errors, every grid and dt: {study_tables.table_path(study, folder).parent / TOTAL_NAME}")
        print(table.attrs["convergence_summary"])


def _print_run_summary(result) -> None:
    counts: dict[str, int] = {}
    for outcome in result.outcomes:
        counts[outcome.status] = counts.get(outcome.status, 0) + 1
    text = ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))
    print(f"{result.folder}/: {text}" + ("" if not result.failed else "; see 'angio-sweep status' for the failures"))


def study_arguments(parser: argparse.ArgumentParser) -> None:
    run_arguments(parser)
    parser.add_argument(
        "--charts-only", action="store_true", help="redraw the charts from the study's existing table; run nothing"
    )


def study(args: argparse.Namespace) -> int:

    not_a_result_file(args.file)
    experiment = load_experiment(args.file, args.overrides, args.sweeps)
    if experiment.study is None:
        raise InputError(f"{args.file}: has no [study] section (use 'angio-sweep run' for a sweep)")
    if args.charts_only:
        _analyse_study(experiment.study, experiment.output_dir(args.out), args.quiet, charts_only=True)
        return EXIT_OK
    return command(args)
