"""``angio-sweep suggest``: the cheapest grid, dt and method that meet an accuracy (a parser of its own).

    angio-sweep suggest SCENE --tol 1e-2 [--measure field_l2] [--time T] [--data FILE ...]

``command(args)`` runs parsed arguments (``add_arguments``), ``suggest_main(argv)``
the arguments after the subcommand; both return the exit status: 0 done, 2 a bad
input, 1 nothing meets the tolerance. Studies themselves run through ``angio-sweep run``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..analysis.errors import MEASURE_TEXT
from ..analysis.workprecision import TABLE_NAME, has_time, read_table, suggest
from ..analysis.workprecision.shipped import is_smoke, provenance_text, read_shipped, shipped_tables
from ..config.messages import did_you_mean
from ..config.scenes import scene_names
from ..sweep.experiment import RESULTS_ROOT
from ..sweep.folder import ANALYSIS_DIR

EXIT_OK, EXIT_NONE, EXIT_INPUT = 0, 1, 2
DESCRIPTION = (
    "The cheapest grid, dt and method that meet an accuracy, from work-precision results: the total "
    "error against each study's reference, plus that reference's own error where the study measured it "
    "(its dt check and its spatial estimate), so that no run is credited with an error below its "
    "reference's."
)


# --- suggest --------------------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``angio-sweep suggest``."""
    p.add_argument("scene", help="scene name, e.g. tumour")
    p.add_argument("--tol", type=float, required=True, help="largest acceptable error, e.g. 1e-2")
    p.add_argument(
        "--measure",
        default="field_l2",
        choices=list(MEASURE_TEXT),
        help="error measure (default field_l2: f, RMS over the domain)",
    )
    p.add_argument("--time", type=float, help="time at which the error counts (default: the study's t_end)")
    p.add_argument(
        "--data",
        nargs="+",
        help="workprecision.nc file(s) (default: every results/<name>/analysis/workprecision.nc of this scene)",
    )
    p.add_argument(
        "--shipped",
        action="store_true",
        help="answer from the tables shipped with the package (angio-sweep ship-table writes them), even when "
        "results/ holds studies of the scene (by default they are used only when it holds none)",
    )
    p.add_argument("--show", type=int, default=4, help="also list this many runner-up choices")


def _read(path: Path):
    """A study's workprecision.nc, or a shipped table's JSON file."""
    return read_shipped(path) if path.suffix == ".json" else read_table(path)


def _tables(scene: str, data, shipped: bool = False) -> list[tuple[Path, object]]:
    """The tables of ``scene``: the files given, else every study's under results/, else (or if ``shipped``)
    the shipped ones."""
    if shipped:
        paths = []
    else:
        paths = [Path(p) for p in data] if data else sorted(RESULTS_ROOT.glob(f"*/{ANALYSIS_DIR}/{TABLE_NAME}"))
    out = []
    for path in paths:
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such results table")
        table = _read(path)
        if table.attrs.get("scene") == scene:
            out.append((path, table))
        elif data:
            raise ValueError(f"{path}: results of scene '{table.attrs.get('scene')}', not '{scene}'")
    if not out and not data:
        out = [(path, read_shipped(path)) for path in shipped_tables(scene)]
        if out:
            why = (
                "as asked (--shipped)"
                if shipped
                else f"no work-precision results of scene '{scene}' under {RESULTS_ROOT}/"
            )
            print(f"{why}: answering from the shipped tables")
            for _, table in out:
                print(f"  {provenance_text(table)}")
    return out


def _source_text(path: Path, table) -> str:
    return f"the shipped table {Path(table.attrs['shipped']).stem}" if "shipped" in table.attrs else str(path)


def _params(table) -> dict:
    text = table.attrs.get("params_json")
    return json.loads(text) if text else {}


def _by_parameter_set(tables) -> list[tuple[str, list]]:
    """[(label, tables)]: one group per model parameter set (mu = 10 and mu = 100 are never mixed).

    The label names the parameters that differ between the sets ("" when there is one set).
    """
    groups: dict[str, list] = {}
    for path, table in tables:
        groups.setdefault(json.dumps(_params(table), sort_keys=True), []).append((path, table))
    params = [json.loads(key) for key in groups]
    differ = sorted({k for p in params for k in p if len({json.dumps(q.get(k)) for q in params}) > 1})
    out = []
    for key, members in groups.items():
        values = json.loads(key)
        label = ", ".join(f"{k} = {values.get(k, '?')}" for k in differ) if differ else ""
        out.append((label or ("parameters not recorded" if not values and len(groups) > 1 else ""), members))
    return out


def _answer(members, args) -> tuple[list, list, list[dict]]:
    """(tables used, [(path, table, why not)], every run measured, cheapest first) for one parameter set.

    Every run (method, grid, dt) is judged against the finest reference that
    measured it (a total error is only as good as its reference): a table whose
    runs all have a finer table's measurement, or that has no errors at the time
    asked (default: the latest time of the set's tables), is set aside, saying why.
    """

    t = args.time if args.time is not None else max(float(tb["time"].values.max()) for _, tb in members)
    ranked = sorted(members, key=lambda m: -m[1].attrs.get("reference_points", 0))
    measured: dict[tuple, dict] = {}
    used, aside = [], []
    for path, table in ranked:
        if not has_time(table, t):
            aside.append((path, table, f"no errors at t = {t:g}"))
            continue
        fresh = [
            p for p in suggest(table, math.inf, args.measure, t) if (p["method"], p["grid"], p["dt"]) not in measured
        ]
        if not fresh:
            aside.append((path, table, "each of its runs is measured against a finer reference in another table"))
            continue
        used.append((path, table))
        for p in fresh:
            measured[(p["method"], p["grid"], p["dt"])] = {
                **p,
                "source": _source_text(path, table),
                "reference": table.attrs["reference"],
                "noise": table.attrs["noise"],
                "smoke": is_smoke(table),
                "study": table.attrs.get("study", "?"),
            }
    return used, aside, sorted(measured.values(), key=lambda p: p["compute_time"])


def _error_text(p: dict) -> str:
    """The run's error against the reference, and what the reference's own error makes of it."""
    text = f"error {p['error']:.3g}"
    if not math.isfinite(p["reference_error"]):
        return text + " (the reference's own error is not measured)"
    below = "; below the reference's own error, so not resolved by it" if p["error"] < p["reference_error"] else ""
    return text + f" (at most {p['bound']:.3g} with the reference's own error {p['reference_error']:.2g}{below})"


def _pick_text(p: dict) -> str:
    return (
        f"grid {p['grid']} (dx = {p['dx']:.4g}), dt = {p['dt']:g}, {p['method']}: {_error_text(p)}, "
        f"compute time to t = {p['time']:g}: {p['compute_time']:.3g} s (whole run with set-up: "
        f"{p['wall_time']:.3g} s)"
    )


def suggest_main(argv=None) -> int:
    """``angio-sweep suggest SCENE --tol TOL``: print the cheapest (grid, dt) meeting TOL and its time."""
    parser = argparse.ArgumentParser(prog="angio-sweep suggest", description=DESCRIPTION)
    add_arguments(parser)
    return command(parser.parse_args(argv))


def command(args: argparse.Namespace) -> int:
    """Run parsed ``add_arguments`` arguments."""
    if args.scene not in scene_names():
        print(
            f"error: unknown scene '{args.scene}'{did_you_mean(args.scene, scene_names())}; expected one of: "
            f"{', '.join(scene_names())}",
            file=sys.stderr,
        )
        return EXIT_INPUT
    if not args.tol > 0:
        print(f"error: --tol must be > 0, got {args.tol}", file=sys.stderr)
        return EXIT_INPUT
    if args.shipped and args.data:
        print(
            "error: --shipped and --data: expected one of them (the shipped tables, or the files given)",
            file=sys.stderr,
        )
        return EXIT_INPUT
    try:
        tables = _tables(args.scene, args.data, args.shipped)
        if not tables:
            raise FileNotFoundError(
                f"no work-precision results for scene '{args.scene}', and no shipped table of it (run e.g. "
                f"'angio-sweep run experiments/wp-{args.scene}.toml', or pass --data)"
            )
        groups = [(label, *_answer(members, args)) for label, members in _by_parameter_set(tables)]
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INPUT
    what = f"{MEASURE_TEXT[args.measure]} within {args.tol:g}"
    found = False
    for label, used, aside, picks in groups:
        found |= _print_group(args, what, label, used, aside, picks)
    return EXIT_OK if found else EXIT_NONE


def _print_group(args, what: str, label: str, used, aside, measured) -> bool:
    """One parameter set's answer; True if a run meets the tolerance."""
    head = f"{args.scene}{' (' + label + ')' if label else ''}"
    for path, table, why in aside:
        print(f"{head}: not used: {_source_text(path, table)} (reference {table.attrs.get('reference')}): {why}")
    picks = [p for p in measured if p["bound"] <= args.tol]
    if not picks:
        where = ", ".join(_source_text(p, t) for p, t in used) or "these tables"
        print(f"{head}: no run in {where} has {what} (total error, space and time, against each study's reference)")
        if measured:
            closest = min(measured, key=lambda p: p["bound"])
            print(f"  the closest: {_smoke_mark(closest)}{_pick_text(closest)}")
        _smoke_note([p for p in measured if p["smoke"]])
        return False
    best = picks[0]
    print(f"{head}: {what} at t = {best['time']:g}{' [SMOKE STUDY: not for conclusions]' if best['smoke'] else ''}")
    print(f"  use {_smoke_mark(best)}{_pick_text(best)}")
    print(
        f"  from {best['source']} (reference {best['reference']}; {best['noise']}; "
        f"its own error: {best['reference_error_text']})"
    )
    coarsest = min(picks, key=lambda p: (p["points"], -p["dt"], p["compute_time"]))
    if coarsest is not best:
        print(f"  coarsest grid that meets it: {_smoke_mark(coarsest)}{_pick_text(coarsest)}")
    for p in picks[1 : 1 + args.show]:
        print(f"  or  {_smoke_mark(p)}{_pick_text(p)}")
    _smoke_note([best, coarsest, *picks[1 : 1 + args.show]])
    return True


def _smoke_mark(p: dict) -> str:
    return "[SMOKE STUDY] " if p["smoke"] else ""


def _smoke_note(shown: list[dict]) -> None:
    """Under an answer built from a smoke study: what that means."""
    studies = sorted({p["study"] for p in shown if p["smoke"]})
    if studies:
        print(
            f"  [SMOKE STUDY]: from {', '.join(studies)}, a smoke study (it checks the pipeline on small grids and "
            "short times): not for conclusions. For an answer to rely on, run a full study (see experiments/wp-*.toml)"
            " or ask the shipped tables (--shipped)"
        )
