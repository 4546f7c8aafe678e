"""``angio-sweep suggest``: the cheapest grid, dt and method that meet an accuracy (a parser of its own).

    angio-sweep suggest SCENE --tol 1e-2 [--measure field_l2] [--time T] [--data FILE ...]

``suggest_main(argv)`` takes the arguments after the subcommand and returns
the exit status: 0 done, 2 a bad input, 1 nothing meets the tolerance.
Studies themselves run through ``angio-sweep run`` (``cli.main``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


EXIT_OK, EXIT_NONE, EXIT_INPUT = 0, 1, 2
DESCRIPTION = ("The cheapest grid, dt and method that meet an accuracy, from work-precision results: the total "
               "error against each study's reference.")


# --- suggest --------------------------------------------------------------------------------


def _suggest_parser() -> argparse.ArgumentParser:
    from ..analysis.errors import MEASURE_TEXT

    p = argparse.ArgumentParser(prog="angio-sweep suggest", description=DESCRIPTION)
    p.add_argument("scene", help="scene name, e.g. tumour")
    p.add_argument("--tol", type=float, required=True, help="largest acceptable error, e.g. 1e-2")
    p.add_argument("--measure", default="field_l2", choices=list(MEASURE_TEXT),
                   help="error measure (default field_l2: f, RMS over the domain)")
    p.add_argument("--time", type=float, help="time at which the error counts (default: the study's t_end)")
    p.add_argument("--data", nargs="+", help="workprecision.nc file(s) (default: every "
                                             "results/*/analysis/workprecision.nc of this scene)")
    p.add_argument("--show", type=int, default=4, help="also list this many runner-up choices")
    return p


def _tables(scene: str, data) -> list[tuple[Path, object]]:
    from ..analysis.workprecision import TABLE_NAME, read_table
    from ..config.experiment import RESULTS_ROOT
    from ..sweep.storage import ANALYSIS_DIR

    paths = [Path(p) for p in data] if data else sorted(RESULTS_ROOT.glob(f"*/{ANALYSIS_DIR}/{TABLE_NAME}"))
    out = []
    for path in paths:
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such results table")
        table = read_table(path)
        if table.attrs.get("scene") == scene:
            out.append((path, table))
        elif data:
            raise ValueError(f"{path}: results of scene '{table.attrs.get('scene')}', not '{scene}'")
    return out


def _params(table) -> dict:
    text = table.attrs.get("params_json")
    return json.loads(text) if text else {}


def _by_parameter_set(tables) -> list[tuple[str, list, list]]:
    """[(label, tables used, tables set aside)]: one group per model parameter set.

    Within a set only the tables with the finest reference answer (a total error is
    only as good as its reference); the label names the parameters that differ
    between the sets ("" when there is one set).
    """
    groups: dict[str, list] = {}
    for path, table in tables:
        groups.setdefault(json.dumps(_params(table), sort_keys=True), []).append((path, table))
    params = [json.loads(key) for key in groups]
    differ = sorted({k for p in params for k in p if len({json.dumps(q.get(k)) for q in params}) > 1})
    out = []
    for key, members in groups.items():
        finest = max(t.attrs.get("reference_points", 0) for _, t in members)
        used = [(p, t) for p, t in members if t.attrs.get("reference_points", 0) == finest]
        aside = [(p, t) for p, t in members if t.attrs.get("reference_points", 0) != finest]
        values = json.loads(key)
        label = ", ".join(f"{k} = {values.get(k, '?')}" for k in differ) if differ else ""
        out.append((label or ("parameters not recorded" if not values and len(groups) > 1 else ""), used, aside))
    return out


def _pick_text(p: dict) -> str:
    return (f"grid {p['grid']} (dx = {p['dx']:.4g}), dt = {p['dt']:g}, {p['method']}: error {p['error']:.3g}, "
            f"compute time to t = {p['time']:g}: {p['compute_time']:.3g} s (whole run with set-up: "
            f"{p['wall_time']:.3g} s)")


def suggest_main(argv=None) -> int:
    """``angio-sweep suggest SCENE --tol TOL``: print the cheapest (grid, dt) meeting TOL and its time."""
    from ..config.scenes import scene_names
    from ..analysis.errors import MEASURE_TEXT

    args = _suggest_parser().parse_args(argv)
    if args.scene not in scene_names():
        print(f"error: unknown scene '{args.scene}'; expected one of: {', '.join(scene_names())}", file=sys.stderr)
        return EXIT_INPUT
    if not args.tol > 0:
        print(f"error: --tol must be > 0, got {args.tol}", file=sys.stderr)
        return EXIT_INPUT
    try:
        tables = _tables(args.scene, args.data)
        if not tables:
            raise FileNotFoundError(f"no work-precision results for scene '{args.scene}' (run e.g. "
                                    f"'angio-sweep run experiments/wp-{args.scene}.toml', or pass --data)")
        groups = [(label, used, aside, _picks(used, args)) for label, used, aside in _by_parameter_set(tables)]
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INPUT
    what = f"{MEASURE_TEXT[args.measure]} within {args.tol:g}"
    found = False
    for label, used, aside, picks in groups:
        found |= _print_group(args, what, label, used, aside, picks)
    return EXIT_OK if found else EXIT_NONE


def _picks(used, args) -> list[dict]:
    from ..analysis.workprecision import suggest

    picks = []
    for path, table in used:
        picks += [{**p, "source": str(path), "reference": table.attrs["reference"], "noise": table.attrs["noise"]}
                  for p in suggest(table, args.tol, args.measure, args.time)]
    return sorted(picks, key=lambda p: p["compute_time"])


def _print_group(args, what: str, label: str, used, aside, picks) -> bool:
    """One parameter set's answer; True if a run meets the tolerance."""
    head = f"{args.scene}{' (' + label + ')' if label else ''}"
    for path, table in aside:
        print(f"{head}: not used: {path} (its reference, {table.attrs.get('reference')}, is coarser than "
              f"{used[0][1].attrs.get('reference')})")
    if not picks:
        print(f"{head}: no run in {', '.join(str(p) for p, _ in used)} has {what} "
              f"(total error, space and time, against each study's reference)")
        return False
    best = picks[0]
    print(f"{head}: {what} at t = {best['time']:g}")
    print(f"  use {_pick_text(best)}")
    print(f"  from {best['source']} (reference {best['reference']}; {best['noise']})")
    coarsest = min(picks, key=lambda p: (p["points"], -p["dt"], p["compute_time"]))
    if coarsest is not best:
        print(f"  coarsest grid that meets it: {_pick_text(coarsest)}")
    for p in picks[1: 1 + args.show]:
        print(f"  or  {_pick_text(p)}")
    return True


if __name__ == "__main__":  # pragma: no cover
    sys.exit(suggest_main())
