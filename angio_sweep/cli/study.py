"""``angio-sweep suggest``: the cheapest grid, dt and method that meet an accuracy (a parser of its own).

    angio-sweep suggest SCENE --tol 1e-2 [--measure field_l2] [--time T] [--data FILE ...]

``suggest_main(argv)`` takes the arguments after the subcommand and returns
the exit status: 0 done, 2 a bad input, 1 nothing meets the tolerance.
Studies themselves run through ``angio-sweep run`` (``cli.main``).
"""

from __future__ import annotations

import argparse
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
    p.add_argument("--data", nargs="+", help="workprecision.nc file(s) (default: every results/*/workprecision.nc "
                                             "of this scene)")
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


def _pick_text(p: dict) -> str:
    return (f"grid {p['grid']} (dx = {p['dx']:.4g}), dt = {p['dt']:g}, {p['method']}: error {p['error']:.3g}, "
            f"compute time to t = {p['time']:g}: {p['compute_time']:.3g} s (whole run with set-up: "
            f"{p['wall_time']:.3g} s)")


def suggest_main(argv=None) -> int:
    """``angio-sweep suggest SCENE --tol TOL``: print the cheapest (grid, dt) meeting TOL and its time."""
    from ..config.scenes import scene_names
    from ..analysis.errors import MEASURE_TEXT
    from ..analysis.workprecision import suggest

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
        picks = []
        for path, table in tables:
            picks += [{**p, "source": str(path), "reference": table.attrs["reference"], "noise": table.attrs["noise"]}
                      for p in suggest(table, args.tol, args.measure, args.time)]
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INPUT
    picks.sort(key=lambda p: p["compute_time"])
    what = f"{MEASURE_TEXT[args.measure]} within {args.tol:g}"
    if not picks:
        print(f"{args.scene}: no run in {', '.join(str(p) for p, _ in tables)} has {what} "
              f"(total error, space and time, against each study's reference)")
        return EXIT_NONE
    best = picks[0]
    print(f"{args.scene}: {what} at t = {best['time']:g}")
    print(f"  use {_pick_text(best)}")
    print(f"  from {best['source']} (reference {best['reference']}; {best['noise']})")
    coarsest = min(picks, key=lambda p: (p["points"], -p["dt"], p["compute_time"]))
    if coarsest is not best:
        print(f"  coarsest grid that meets it: {_pick_text(coarsest)}")
    for p in picks[1: 1 + args.show]:
        print(f"  or  {_pick_text(p)}")
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(suggest_main())
