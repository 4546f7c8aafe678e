"""The ``angio-sweep`` command.

Subcommands register themselves with ``@subcommand`` (name, one-line
description, argument setup), so later ones (plan, status, plot, bench) are a
function each. Exit codes: 0 success, 1 a run failed, 2 invalid input (a
one-line ``error: ...`` on stderr, never a traceback).

Why one module of ~500 lines: the subcommand table, a short handler each; the commands with much behaviour delegate (plotting.folder, bench, analysis.claims, cli.study).
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from ..config.schema import CONFIG_SECTIONS, RunConfig
from ..config.messages import ConfigError
from ..model.params import PARAMS
from .study import DESCRIPTION as SUGGEST_DESCRIPTION

EXIT_OK, EXIT_RUN_FAILED, EXIT_INVALID = 0, 1, 2


class InputError(Exception):
    """Invalid user input that is not a configuration (e.g. an unreadable result file)."""


@dataclass(frozen=True)
class Subcommand:
    name: str
    description: str
    handler: Callable[[argparse.Namespace], int]
    arguments: Callable[[argparse.ArgumentParser], None]


SUBCOMMANDS: dict[str, Subcommand] = {}


def _no_arguments(parser: argparse.ArgumentParser) -> None:
    """For subcommands that take no arguments."""


def subcommand(name: str, description: str, arguments=_no_arguments):
    """Register the decorated ``handler(args) -> exit code`` as ``angio-sweep <name>``."""

    def register(handler):
        SUBCOMMANDS[name] = Subcommand(name, description, handler, arguments)
        return handler

    return register


def _experiment_file(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE", help="experiment file (TOML), e.g. experiments/quick.toml")
    parser.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE",
                        help="override a key of the file, e.g. --set params.mu=100 --set grid.shape=[128,128] "
                             "(VALUE is a TOML value; checked like the file; recorded in each result; new run ids)")


def _run_arguments(parser: argparse.ArgumentParser) -> None:
    _experiment_file(parser)
    parser.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: results/<experiment name>/)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="local dask worker processes (default: all cores; serial when one run is left)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on an existing dask.distributed cluster, e.g. tcp://10.0.0.5:8786")
    where.add_argument("--serial", action="store_true", help="run in this process, one run after the other")
    parser.add_argument("--threads", type=int, metavar="N",
                        help="numba threads for each run (the CG solve of very large grids uses them; default: all "
                             "cores serially, cores / workers on local dask). Give 1 to each of several runners "
                             "sharing one machine: oversubscribed threads slow a run many times over")
    parser.add_argument("--retry-failed", action="store_true",
                        help="run again the runs whose result is 'failed' (by default a failure is a kept result)")
    parser.add_argument("--overwrite", action="store_true", help="run everything again, even completed results")
    parser.add_argument("--claim-timeout", type=float, default=600.0, metavar="SECONDS",
                        help="a claim whose runner shows no heartbeat for this long is stale and taken over "
                             "(finite, >= 4; default: 600)")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    parser.add_argument("--no-dashboard", action="store_true",
                        help="start a local dask cluster without its dashboard (by default on a free port of 127.0.0.1)")
    parser.add_argument("--dry-run", action="store_true", help="show what would run ('angio-sweep plan'); write nothing")


def _folder_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", type=Path, metavar="DIR|FILE",
                        help="a results folder written by 'angio-sweep run', or the experiment file")
    parser.add_argument("--out", type=Path, metavar="DIR", help="with FILE: its output folder, if not the default")


def _plan_arguments(parser: argparse.ArgumentParser) -> None:
    _experiment_file(parser)
    parser.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: results/<experiment name>/)")
    parser.add_argument("--no-timing", action="store_true",
                        help="estimate only from earlier results in the folder, without a short timing run")
    parser.add_argument("--runs", action="store_true", help="list every run with its coordinates and state")


def _show_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE.nc", help="a result file written by 'angio-sweep run'")


# --- summaries -----------------------------------------------------------------------


def _section_text(data: dict) -> str:
    return ", ".join(f"{key} = {value}" for key, value in data.items() if value is not None)


def config_summary(config: RunConfig) -> str:
    """The resolved configuration, one line per section; params list only what differs from Table 1."""
    data = config.model_dump(mode="json")
    changed = {k: v for k, v in data["params"].items() if v != PARAMS[k].default}
    params = f"{_section_text(changed)} (others at defaults)" if changed else "all at defaults"
    lines = [
        f"  scene    {config.scene}, seed = {config.seed}",
        f"  params   {params}",
        f"  time     {_section_text(data['time'])} ({config.time.steps} steps)",
    ]
    lines += [f"  {key:<10} {_section_text(data[key])}" for key in
              (s for s in CONFIG_SECTIONS if s not in ("params", "time"))]
    return "\n".join(lines)


# --- subcommands ---------------------------------------------------------------------


def _not_a_result_file(path: Path) -> None:
    """A result file (netCDF / HDF5) given where an experiment file belongs: say what to do with it."""
    if not path.is_file():  # a FIFO would block the open: load_experiment refuses what is not a regular file
        return
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except OSError:
        return  # load_experiment says why
    if path.suffix == ".nc" or magic[:3] == b"CDF" or magic == b"\x89HDF":
        raise InputError(f"{path}: this is a result file, not an experiment file; "
                         f"use 'angio-sweep rerun {path}' to run it again, 'angio-sweep show {path}' to see it")


@subcommand("run", "Validate an experiment file, then run its runs (serially, on local dask processes or on a "
            "dask cluster) and write one netCDF file per run to results/<name>/<run id>.nc. Completed results "
            "are kept and skipped; failed ones are kept unless --retry-failed.", _run_arguments)
def _cmd_run(args: argparse.Namespace) -> int:
    from ..sweep.backends import BackendError
    from ..sweep.locks import timeout_problem
    from ..sweep.runner import SweepOptions, run_sweep
    from ..config.experiment import load_experiment

    _not_a_result_file(args.file)
    if getattr(args, "dry_run", False):
        args.no_timing, args.runs = False, False
        return _cmd_plan(args)
    experiment = load_experiment(args.file, args.overrides)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: expected an integer >= 1, got {args.workers}")
    if args.threads is not None and args.threads < 1:
        raise InputError(f"--threads: expected an integer >= 1, got {args.threads}")
    if problem := timeout_problem(args.claim_timeout):
        raise InputError(problem)
    mode = "serial" if args.serial else "scheduler" if args.scheduler else "local" if args.workers else "auto"
    options = SweepOptions(out_dir=args.out, mode=mode, workers=args.workers, scheduler=args.scheduler,
                           threads=args.threads, retry_failed=args.retry_failed, overwrite=args.overwrite,
                           stale_after=args.claim_timeout, quiet=args.quiet,
                           dashboard=not getattr(args, "no_dashboard", False))
    if experiment.explore is not None:
        return _explore(experiment, options, args.quiet)
    try:
        result = run_sweep(experiment, options)
    except BackendError as err:
        raise InputError(str(err)) from None
    except BrokenPipeError:
        raise
    except OSError as err:  # an unwritable --out, a full disk: one line naming the folder, exit 2
        from ..sweep.storage import ResultsWriteError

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
    from ..analysis.scalars import run_values
    from ..sweep.backends import BackendError
    from ..sweep.explore import explore
    from ..sweep.runner import run_sweep

    search = experiment.explore

    def values_of(folder, run_id):
        values = run_values(folder, run_id, [search.metric], [search.time])
        return None if values is None else float(values[0, 0])

    try:
        table, path = explore(experiment, options, run_sweep, values_of)
    except BackendError as err:
        raise InputError(str(err)) from None
    except ValueError as err:  # an unknown metric or time, found at the first probe
        raise InputError(f"{experiment.path}: 'explore': {err}") from None
    if not quiet:
        print(f"{experiment.name}: {search.key} where {search.metric} at t = {search.time:g} crosses "
              f"{search.level:g} -> {path}")
        for i, label in enumerate(table["search"].values.tolist()):
            row = table.isel(search=i)
            where = f"{search.over_key} = {label}: " if search.over_key else ""
            if str(row["outcome"].values) == "converged":
                print(f"  {where}{float(row['threshold']):.4g} (bracket [{float(row['low']):.4g}, "
                      f"{float(row['high']):.4g}], {int(row['probes'])} probes)")
            else:
                print(f"  {where}{row['outcome'].values} (bracket [{float(row['low']):.4g}, {float(row['high']):.4g}],"
                      f" {int(row['probes'])} probes)")
    outcomes = table["outcome"].values.tolist()
    if "no crossing" in outcomes or "failed runs" in outcomes:  # no threshold found: not a success
        if "no crossing" in outcomes:
            print(f"{experiment.path}: 'explore.bracket': {search.metric} at t = {search.time:g} is on one side "
                  f"of {search.level:g} at both ends of {outcomes.count('no crossing')} search(es): widen the "
                  f"bracket or change the level", file=sys.stderr)
        return EXIT_RUN_FAILED
    return EXIT_OK


def _analyse_study(study, folder: Path, quiet: bool = False, charts_only: bool = False) -> None:
    """A study's table (built from its runs, or read back with ``charts_only``) and charts, in the folder."""
    from ..analysis import study_tables

    try:
        table = study_tables.read(study, folder) if charts_only else study_tables.tabulate(study, folder)[0]
    except (FileNotFoundError, ValueError) as err:  # ValueError: a table of another format
        raise InputError(str(err)) from None
    paths = study_tables.charts(study, table, folder)
    if quiet:
        return
    print(f"{study.name}: table {study_tables.table_path(study, folder)}, {len(paths)} chart"
          f"{'s' if len(paths) != 1 else ''}:")
    for path in paths:
        print(f"  {path}")
    if study.kind == "work-precision":
        from ..analysis.workprecision import TOTAL_NAME

        print(f"  total errors, every grid and dt: {study_tables.table_path(study, folder).parent / TOTAL_NAME}")
        print(table.attrs["convergence_summary"])


def _print_run_summary(result) -> None:
    counts: dict[str, int] = {}
    for outcome in result.outcomes:
        counts[outcome.status] = counts.get(outcome.status, 0) + 1
    text = ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))
    print(f"{result.folder}/: {text}" + ("" if not result.failed else "; see 'angio-sweep status' for the failures"))


TIMING_VARIABLES = ("elapsed", "elapsed_cpu")  # clock readings: differ between any two runs
RERUN_KEPT_ATTRS = ("experiment_name", "experiment_file_path", "experiment_file_text", "experiment_file_sha256",
                    "experiment_file_bytes", "experiment_file_text_truncated", "run_id", "sweep_dims", "overrides")


def _rerun_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="RESULT.nc", help="a result file written by 'angio-sweep run'")
    parser.add_argument("--out", type=Path, metavar="DIR|FILE.nc",
                        help="where to write the new result: a file, or a folder (then <folder>/<file name>); "
                             "default: rerun/<file name> beside the original, which is never overwritten")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")


def differing_variables(a, b, exclude=TIMING_VARIABLES) -> list[str]:
    """Names of the data variables and coordinates that are not bitwise equal in ``a`` and ``b`` (NaN == NaN)."""
    import numpy as np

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


@subcommand("rerun", "Run a result file's configuration again (its config_json: the whole RunConfig) and write "
            "the new result atomically to --out (default: rerun/ beside it; the original is never overwritten); "
            "says whether every data variable is bitwise the original's (timings excluded). Exit 1 if not.",
            _rerun_arguments)
def _cmd_rerun(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from .. import __version__ as version
    from ..sweep.backends import compute_run
    from ..sweep.progress import run_display
    from ..sweep.provenance import experiment_text_problem, git_info
    from ..sweep.storage import read_run, write_run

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
        raise InputError(f"{args.file}: its configuration does not validate in angio_sweep {version} (written by "
                         f"{original.attrs.get('angio_sweep_version', 'an unknown version')}): "
                         f"{err.errors()[0].get('msg', err)}") from None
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
        raise InputError(f"{dest.parent}: cannot write the new result there ({err.strerror or err}); "
                         f"choose another --out") from None
    attrs = {k: original.attrs[k] for k in original.attrs
             if k in RERUN_KEPT_ATTRS or k.startswith("sweep_")}
    attrs.update({"angio_sweep_version": version, **git_info(), "rerun_of": str(args.file.resolve()),
                  "rerun_of_started": str(original.attrs.get("started", ""))})
    if not args.quiet:
        print(f"rerun {args.file} (run {original.attrs.get('run_id', '?')}, {config.time.steps} steps) -> {dest}")
    callback, close = run_display(config, sys.stdout, original.attrs.get("run_id", "")) if not args.quiet \
        else (None, lambda: None)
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
        print(f"{dest}: {ds.attrs['status']} in {ds.attrs['wall_time']:.2f} s; "
              + ("every data variable bitwise equal to the original's (timings excluded)" if not differ
                 else f"differs from the original in {', '.join(differ)}"))
        written_by = original.attrs.get("angio_sweep_version")
        if differ and written_by and written_by != version:
            print(f"  (the original was written by angio_sweep {written_by}, this is {version})")
    return EXIT_RUN_FAILED if differ else EXIT_OK


@subcommand("validate", "Check an experiment file without running it: every run of its sweep is validated and "
            "all problems are reported; prints the axes, the number of runs and each run's resolved "
            "configuration (the first 3 of a sweep unless --all).",
            lambda parser: (_experiment_file(parser),
                            parser.add_argument("--all", action="store_true", help="print every run's config")))
def _cmd_validate(args: argparse.Namespace) -> int:
    from ..config.experiment import load_experiment
    from ..config.resources import memory_lines

    _not_a_result_file(args.file)
    experiment = load_experiment(args.file, args.overrides)
    runs = experiment.sweep.unique_runs
    n = len(runs)
    print(f"{args.file}: valid, {n} run{'s' if n != 1 else ''} -> {experiment.output_dir()}/")
    for line in _axes_lines(experiment.sweep):
        print(line)
    for line in memory_lines(planned.config for planned in runs):
        print(line)
    shown = runs if args.all or n <= 3 else runs[:3]
    for i, planned in enumerate(shown, 1):
        print(f"run {i}/{n}  id {planned.run_id}  name {planned.config.name}"
              + (f"  {planned.label}" if planned.label else ""))
        print(config_summary(planned.config))
    if len(shown) < n:
        print(f"... {n - len(shown)} more (--all prints them)")
    return EXIT_OK


def _value_text(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _axes_lines(sweep) -> list[str]:
    if sweep.coordinates:  # a points design: what varies along its points
        n, distinct = len(sweep.runs), len(sweep.unique_runs)
        lines = [f"  {sweep.dims[0]}s: {n}" + (f" ({distinct} distinct runs: some points share one)"
                                                if distinct != n else "")]
        for name, values in sweep.coordinates.items():
            seen = list(dict.fromkeys(map(_value_text, values)))
            lines.append(f"    {name:<8} ({len(seen)}) {' | '.join(seen[:8])}{' ...' if len(seen) > 8 else ''}")
        return lines
    lines = []
    for axis in sweep.axes:
        keys = ", ".join(axis.keys)
        labels = ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in axis.labels)
        lines.append(f"  axis {axis.name:<8} ({len(axis.labels)}) {keys}: {labels}")
    return lines


@subcommand("plan", "Show what running an experiment file would do: the runs it expands to (count, axes and "
            "values), which already have results in the output folder, and an estimate of the cost (from "
            "earlier results there, else from a short timing run).", _plan_arguments)
def _cmd_plan(args: argparse.Namespace) -> int:
    from ..sweep.estimate import estimate_sweep
    from ..sweep.runner import sweep_states
    from ..config.experiment import load_experiment

    _not_a_result_file(args.file)
    experiment = load_experiment(args.file, args.overrides)
    folder = experiment.output_dir(args.out)
    sweep = experiment.sweep
    runs = sweep.unique_runs
    states = sweep_states(folder, runs)
    counts: dict[str, int] = {}
    for state in states.values():
        counts[state["state"]] = counts.get(state["state"], 0) + 1
    print(f"{args.file}: {len(runs)} runs -> {folder}/")
    for line in _axes_lines(sweep):
        print(line)
    print("  results: " + ", ".join(f"{counts.get(k, 0)} {k}" for k in ("completed", "failed", "running", "missing")))
    if args.runs:
        for planned in runs:
            print(f"  {planned.run_id}  {states[planned.run_id]['state']:<9}  {planned.label or '-'}")
    todo = [p for p in runs if states[p.run_id]["state"] in ("missing",)]
    estimate = estimate_sweep(folder, runs, todo, probe=not args.no_timing)
    for line in estimate.lines():
        print(line)
    return EXIT_OK


def _status_arguments(parser: argparse.ArgumentParser) -> None:
    _folder_argument(parser)
    parser.add_argument("--verify", action="store_true",
                        help="read every result file back whole, even those the run index has (a damage that kept "
                             "a file's size and mtime)")


@subcommand("status", "Show the state of a sweep's results folder: runs completed, failed (with their reasons), "
            "running (claimed by a live runner), missing and corrupt (a result file whose data does not read back: "
            "each file is read once, then answered from the run index while its size and mtime stay; --verify "
            "reads them all again), and files that belong to no run of the sweep.",
            _status_arguments)
def _cmd_status(args: argparse.Namespace) -> int:
    from ..sweep.runlog import read_log
    from ..sweep.runner import sweep_states

    folder, manifest = _sweep_folder(args)
    # every result read back once (damaged files are found), then from the index while unchanged
    states = sweep_states(folder, manifest["runs"], verify=True, reread=args.verify)
    counts: dict[str, int] = {}
    for state in states.values():
        counts[state["state"]] = counts.get(state["state"], 0) + 1
    print(f"{folder}/: experiment {manifest['experiment']}, {len(manifest['runs'])} runs over "
          f"{' x '.join(f'{d} {n}' for d, n in zip(manifest['dims'], manifest['shape'])) or 'no axes'}")
    print("  " + ", ".join(f"{counts.get(k, 0)} {k}" for k in ("completed", "failed", "running", "missing"))
          + (f", {counts['corrupt']} corrupt ('run' computes them again)" if counts.get("corrupt") else ""))
    for run in manifest["runs"]:
        state = states[run["run_id"]]
        coords = " ".join(f"{k}={v}" for k, v in run["coords"].items()) or "-"
        if state["state"] == "corrupt":
            print(f"  corrupt  {run['run_id']}  {coords}  {state.get('corrupt_reason', '')}")
        elif state["state"] == "failed":
            reason = " ".join(str(state.get("failure_reason", "")).split())
            print(f"  failed   {run['run_id']}  {coords}  at step {state.get('failure_step', '?')}: {reason}")
        elif state["state"] == "running":
            holder = state["holder"] or {}
            claim = (f"claimed by pid {holder.get('pid')} on {holder.get('host')} since {holder.get('time')}"
                     if "pid" in holder or "host" in holder else
                     "an unreadable lock file: being written, or garbage taken over once unchanged for a minute")
            print(f"  running  {run['run_id']}  {coords}  ({claim})")
    known = {f"{r['run_id']}.nc" for r in manifest["runs"]}
    others = sorted(p.name for p in folder.glob("*.nc") if p.name not in known)
    if others:
        print(f"  {len(others)} result file{'s' if len(others) != 1 else ''} not in this sweep (an earlier "
              f"configuration?): {', '.join(others[:5])}{' ...' if len(others) > 5 else ''}")
    derived = _derived_files(folder)
    if derived:
        print(f"  derived (not runs): {derived}")
    events = read_log(folder)
    if events:
        last = events[-1]
        print(f"  last event: {last.get('event')} at {last.get('time')} ({len(events)} events in the run log)")
    return EXIT_OK


def _derived_files(folder: Path) -> str:
    """What a folder holds beside its runs: the tables in analysis/, the count of figures/."""
    from ..sweep.storage import ANALYSIS_DIR, FIGURES_DIR

    parts = []
    tables = sorted(p.name for p in (folder / ANALYSIS_DIR).glob("*") if not p.name.startswith("."))
    if tables:
        parts.append(f"{ANALYSIS_DIR}/ ({', '.join(tables)})")
    figures = [p for p in (folder / FIGURES_DIR).glob("*") if p.is_file()]
    if figures:
        parts.append(f"{FIGURES_DIR}/ ({len(figures)} file{'s' if len(figures) != 1 else ''})")
    return "; ".join(parts)


def _sweep_folder(args) -> tuple[Path, dict]:
    """(folder, manifest) from a results folder or an experiment file."""
    from ..sweep.storage import build_manifest, read_manifest

    target = args.target
    if target.is_file() and target.suffix == ".toml":
        from ..config.experiment import load_experiment

        experiment = load_experiment(target)
        return experiment.output_dir(args.out), build_manifest(experiment)
    folder = target.parent if target.is_file() else target
    try:
        return folder, read_manifest(folder)
    except (OSError, ValueError) as err:
        raise InputError(str(err)) from None


def _bench_arguments(parser: argparse.ArgumentParser) -> None:
    from ..bench.sweep import add_arguments

    add_arguments(parser)


@subcommand("bench-sweep", "Benchmark the sweep runner on the paper sweep (or a reduced copy: --grid, --t-end, "
            "--replicates, --subset): wall time serial vs local dask, overhead per run, numba caching, size on "
            "disk per run; a reduced run extrapolates to the full sweep and says how.", _bench_arguments)
def _cmd_bench_sweep(args: argparse.Namespace) -> int:
    from ..bench.sweep import main as bench

    try:
        return bench(args)
    except ValueError as err:
        raise InputError(str(err)) from None


def _delegate(module: str, handler_name: str = "command"):
    """(arguments, handler) of a subcommand whose parser and command live in ``module``,
    imported only when that subcommand is used (they pull in the simulator)."""
    import importlib

    def arguments(parser: argparse.ArgumentParser) -> None:
        importlib.import_module(module).add_arguments(parser)

    def handler(args: argparse.Namespace) -> int:
        return getattr(importlib.import_module(module), handler_name)(args)

    return arguments, handler


_DELEGATES = (
    ("bench", "angio_sweep.bench.model", "command",
     "Benchmark the simulator: the tumour scene to t = 30 with this project's stepper beside py-pde's explicit "
     "Euler (extrapolated from a short run), compile times, second-run overhead, the M = 0 model; or "
     "(--reductions T) the time and error of each reduction."),
    ("bench-scale", "angio_sweep.bench.scale", "command",
     "Benchmark the orchestration on a design of thousands of tiny runs (--runs, default 5000): runner overhead "
     "per run, serial run, re-run, status and open_sweep (time and memory), each beside its goal and beside the "
     "code path without the run index."),
    ("claims", "angio_sweep.analysis.claims", "command",
     "Measure the paper's qualitative claims on its scenes at each grid and print which hold, with the numbers."),
    ("plot", "angio_sweep.plotting.folder", "plot_command",
     "Draw the figures of result folders into <DIR>/figures/: the paper's figure set, faceted comparisons, "
     "metric plots, animations (failed runs are marked)."),
)


# commands with a parser of their own: main() hands them the rest of the command line
_PASSTHROUGH = {
    "suggest": ("angio_sweep.cli.study", "suggest_main", SUGGEST_DESCRIPTION),
}


def _study_arguments(parser: argparse.ArgumentParser) -> None:
    _run_arguments(parser)
    parser.add_argument("--charts-only", action="store_true",
                        help="redraw the charts from the study's existing table; run nothing")


@subcommand("study", "Run a file with a [study] section: the same as 'run' (its table goes to <DIR>/analysis/, "
            "its charts to <DIR>/figures/); with --charts-only, redraw the charts from the existing table.",
            _study_arguments)
def _cmd_study(args: argparse.Namespace) -> int:
    from ..config.experiment import load_experiment

    _not_a_result_file(args.file)
    experiment = load_experiment(args.file, args.overrides)
    if experiment.study is None:
        raise InputError(f"{args.file}: has no [study] section (use 'angio-sweep run' for a sweep)")
    if args.charts_only:
        _analyse_study(experiment.study, experiment.output_dir(args.out), args.quiet, charts_only=True)
        return EXIT_OK
    return _cmd_run(args)


def _sensitivity_arguments(parser: argparse.ArgumentParser) -> None:
    from ..analysis.sensitivity import DEFAULT_METRICS

    parser.add_argument("target", type=Path, metavar="DIR", help="the results folder of a morris or sobol design")
    parser.add_argument("--metric", dest="metrics", action="extend", nargs="+", metavar="NAME",
                        help=f"metrics or per-snapshot run variables (default: {', '.join(DEFAULT_METRICS)})")
    parser.add_argument("--time", dest="times", type=float, action="extend", nargs="+", metavar="T",
                        help="saved times at which to take them (default: the last saved time)")
    parser.add_argument("--resamples", type=int, default=1000, metavar="N",
                        help="bootstrap resamples of the confidence intervals (default 1000)")
    parser.add_argument("--partial", action="store_true",
                        help="Morris: use the trajectories whose runs all completed (a design still running, or "
                             "with failed runs); the table and charts say how many")


@subcommand("sensitivity", "Sensitivity indices of a finished sampling design (Morris mu*/sigma or Sobol S1/ST, "
            "with bootstrap confidence intervals) for each metric: a table in <DIR>/analysis/sensitivity.nc, "
            "charts in <DIR>/figures/, and the parameters ranked.", _sensitivity_arguments)
def _cmd_sensitivity(args: argparse.Namespace) -> int:
    import numpy as np

    from ..analysis import sensitivity
    from ..plotting.sensitivity import chart_sensitivity
    from ..sweep.storage import FIGURES_DIR

    try:
        table = sensitivity.analyse(args.target, metrics=args.metrics or sensitivity.DEFAULT_METRICS,
                                    times=args.times, num_resamples=args.resamples, partial=args.partial)
    except (FileNotFoundError, ValueError) as err:
        raise InputError(str(err)) from None
    path = sensitivity.write(table, args.target)
    charts = chart_sensitivity(table, args.target / FIGURES_DIR)
    key, conf = ("mu_star", "mu_star_conf") if table.attrs["design"] == "morris" else ("ST", "ST_conf")
    print(f"{args.target}/: {table.attrs['design']} design, {table.sizes['sample']} samples -> {path}")
    for metric in table["metric"].values.tolist():
        for t in table["time"].values.tolist():
            sel = table.sel(metric=metric, time=t)
            if not np.isfinite(sel[key].values).any():
                print(f"  {metric} at t = {t:g}: no indices ({int(sel['n_failed'])} runs without a value"
                      + (")" if args.partial else "; --partial uses the complete trajectories)"))
                continue
            order = np.argsort(-sel[key].values)
            ranked = ", ".join(f"{sel['parameter'].values[i]} {sel[key].values[i]:.3g} +- {sel[conf].values[i]:.2g}"
                               for i in order)
            used = (f" ({int(sel['n_trajectories'])} of {table.attrs['samples']} trajectories)"
                    if int(sel["n_failed"]) else "")
            print(f"  {metric} at t = {t:g}, by {key}{used}: {ranked}")
    for chart in charts:
        print(f"  {chart}")
    return EXIT_OK


def _passthrough_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="arguments of the command")


def _register_delegates() -> None:
    for name, module, handler_name, description in _DELEGATES:
        arguments, handler = _delegate(module, handler_name)
        subcommand(name, description, arguments)(handler)
    for name, (module, function, description) in _PASSTHROUGH.items():
        subcommand(name, description, _passthrough_arguments)(_passthrough_handler(module, function))


def _passthrough_handler(module: str, function: str):
    def handler(args: argparse.Namespace) -> int:
        import importlib

        return getattr(importlib.import_module(module), function)(args.rest)

    return handler


_register_delegates()


@subcommand("params", "List the model parameters (Table 1 and ours) with default, unit, range and meaning.")
def _cmd_params(args: argparse.Namespace) -> int:
    from ..model.params import params_table

    print(params_table())
    return EXIT_OK


@subcommand("scenes", "List the built-in scenes (the paper's section 4) that experiment files can start from.")
def _cmd_scenes(args: argparse.Namespace) -> int:
    from ..config.scenes import SCENES, scene_names

    width = max(map(len, scene_names()))
    for name in scene_names():
        print(f"{name:<{width}}  {SCENES[name]['description']}")
    return EXIT_OK


@subcommand("show", "Print the contents of a result file (variables, coordinates) and its run status.",
            _show_arguments)
def _cmd_show(args: argparse.Namespace) -> int:
    from ..sweep.storage import open_run

    if args.file.is_dir():
        raise InputError(f"{args.file}: a folder, not a result file; 'angio-sweep status {args.file}' shows a "
                         f"results folder, 'angio-sweep show {args.file}/<run id>.nc' one of its runs")
    try:
        with open_run(args.file) as ds:
            print(ds)
            print()
            for key in ("status", "failure_reason", "failure_step", "failure_time", "wall_time", "steps_taken",
                        "started", "experiment_file_path"):
                if key in ds.attrs:
                    print(f"{key:<21} {ds.attrs[key]}")
    except (OSError, ValueError) as err:
        raise InputError(f"{args.file}: cannot read result file: {err}") from None
    return EXIT_OK


def _ensemble_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folder", type=Path, metavar="FOLDER", help="a sweep's results folder with a replicate axis")
    parser.add_argument("--metrics", nargs="+", default=["vessel_area", "vessel_length", "leading_x"],
                        metavar="NAME", help="metrics (analysis.metrics.compute_metrics names); default: "
                                             "vessel_area vessel_length leading_x")
    parser.add_argument("--times", nargs="+", type=float, default=None, metavar="T",
                        help="times (snapshots the runs have); default: the last field snapshot")
    parser.add_argument("--by", default=None, metavar="DIM", help="the sweep dim to compare along (e.g. grid)")
    parser.add_argument("--reference", default=None, metavar="LABEL",
                        help="the label of --by the others are differenced against (e.g. 1000)")
    parser.add_argument("--replicate", default="seed", metavar="DIM", help="the replicate dim (default: seed)")
    parser.add_argument("--threshold", type=float, default=0.5, help="vessel threshold: f < THRESHOLD (default 0.5)")


@subcommand("ensemble", "Print ensemble statistics of a sweep's metrics over its replicates (seeds): mean, standard "
            "error and n per label of --by and time, and with --reference each label's difference from the "
            "reference's mean with its unpaired and paired (same seed) standard errors. Only completed runs count.",
            _ensemble_arguments)
def _cmd_ensemble(args: argparse.Namespace) -> int:
    from ..analysis.ensemble import ensemble_table, format_table
    from ..plotting.collection import load_collection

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
        table = ensemble_table(values, args.metrics, times, by=args.by, reference=reference,
                               replicate=args.replicate)
    except ValueError as err:
        raise InputError(str(err)) from None
    print(f"{args.folder}: {collection.name}, mean and standard error over '{args.replicate}' "
          f"(completed runs only; vessel: f < {args.threshold:g})")
    print(format_table(table))
    return EXIT_OK


# --- entry point ---------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="angio-sweep",
        description="Simulate a multicellular model of angiogenesis (cells + Cahn-Hilliard fibronectin) "
                    "from TOML experiment files.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in SUBCOMMANDS.values():
        sub = commands.add_parser(command.name, help=command.description, description=command.description)
        command.arguments(sub)
        sub.set_defaults(handler=command.handler)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``angio-sweep`` with ``argv`` (default: the command line) and return the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in _PASSTHROUGH:  # its own parser, so that its --help is the full one
        import importlib

        module, function, _ = _PASSTHROUGH[argv[0]]
        try:
            return getattr(importlib.import_module(module), function)(argv[1:])
        except SystemExit as exit_:  # its --help or a usage error: argparse has printed the message
            return exit_.code if isinstance(exit_.code, int) else EXIT_INVALID
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exit_:  # --help, --version, usage errors: argparse has printed its message
        return exit_.code if isinstance(exit_.code, int) else EXIT_INVALID
    try:
        return args.handler(args)
    except (ConfigError, InputError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into a reader that stopped early, e.g. `| head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when Python flushes
        return 141


if __name__ == "__main__":
    sys.exit(main())
