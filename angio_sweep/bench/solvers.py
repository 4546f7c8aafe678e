"""CG variants from one saved state of the tumour scene, in one process: time, iterations, and their change.

    python -m angio_sweep.bench.solvers STATE.npz STEPS VARIANT [VARIANT ...] [--n N]

``STATE.npz`` is a state saved by ``bench.stepping`` (``none``: t = 0 on n x n). Variants: ``jacobi``
(Jacobi-CG) or ``mg`` (one multigrid V-cycle per iteration), with a suffix ``-x`` (the extrapolated initial
guess) or ``-3`` (three-step; none: the previous increments), and options ``:rtol=R``, ``:K=N`` (the
hierarchy's rebuild period), ``:deg=N`` (Chebyshev degree), ``:threaded``. Each prints wall and CPU time of
STEPS steps (after one untimed step: compilation), CG iterations (mean, max) and the multigrid counters;
then each variant's change in f and in the cells against the first. On a machine shared with other jobs
compare the CPU times of serial variants: wall time also counts the waits for a core.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from .stepping import load_state, tumour

GUESSES = {"x": "extrapolated", "3": "three-step"}


def solver_options(variant: str) -> dict:
    """``SemiImplicitSolver`` options of a variant name (see the module docstring)."""
    name, *opts = variant.split(":")
    kw = dict(o.split("=", 1) if "=" in o else (o, "1") for o in opts)
    unknown = set(kw) - {"rtol", "K", "deg", "threaded"}
    if name.split("-")[0] not in ("jacobi", "mg") or unknown:
        raise ValueError(f"unknown variant {variant!r}: jacobi[-x|-3] or mg[-x|-3], options :rtol= :K= :deg= :threaded")
    options = {"threaded": "threaded" in kw, "preconditioner": "jacobi"}
    if name.startswith("mg"):
        options.update(
            preconditioner="multigrid", mg_rebuild_every=int(kw.get("K", 100)), mg_degree=int(kw.get("deg", 1))
        )
    options["initial_guess"] = GUESSES.get(name.rsplit("-", 1)[-1], "previous")
    if "rtol" in kw:
        options["rtol"] = float(kw["rtol"])
    return options


def run_variant(n: int, state: dict | None, steps: int, variant: str) -> dict:
    """One variant from ``state``: its figures and its end state."""
    run = tumour(n, state, **solver_options(variant))
    run.advance(1)  # compiles or loads the kernels; every variant takes the same step untimed
    info = run.solver.info
    i0 = info["cg_iterations_total"]
    info["cg_iterations_max"] = 0
    w0, c0 = time.perf_counter(), time.process_time()
    field, cells = run.advance(steps)
    return {
        "variant": variant,
        "wall": time.perf_counter() - w0,
        "cpu": time.process_time() - c0,
        "field": field,
        "cells": cells,
        "cg_mean": (info["cg_iterations_total"] - i0) / steps,
        "cg_max": info["cg_iterations_max"],
        "mg": {k: v for k, v in info.items() if k.startswith("mg_")},
        "end": run.state(),
    }


def report(rows: list[dict]) -> str:
    lines = [
        f"{r['variant']:28s} wall {r['wall']:7.2f} s CPU {r['cpu']:7.2f} s (field {r['field']:.2f} s, cells and H "
        f"{r['cells']:.2f} s); CG mean {r['cg_mean']:6.1f} max {r['cg_max']:4d} {r['mg']}"
        for r in rows
    ]
    base = rows[0]
    for r in rows[1:]:
        df = np.abs(r["end"]["f"] - base["end"]["f"]).max()
        dx = np.abs(r["end"]["x"] - base["end"]["x"]).max()
        lines.append(f"{r['variant']:28s} against {base['variant']}: max |df| {df:.3g}, max |dx| {dx:.3g}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m angio_sweep.bench.solvers", description=__doc__.splitlines()[0])
    parser.add_argument("state", help="a state saved by bench.stepping, or 'none' (t = 0)")
    parser.add_argument("steps", type=int)
    parser.add_argument("variants", nargs="+", metavar="VARIANT")
    parser.add_argument("--n", type=int, default=1000, help="grid n x n when the state is 'none' (default 1000)")
    args = parser.parse_args(argv)
    for v in args.variants:
        try:
            solver_options(v)
        except ValueError as err:
            parser.error(str(err))
    state = None if args.state == "none" else load_state(args.state)
    n = args.n if state is None else int(state["f"].shape[0])
    rows = []
    for v in args.variants:
        rows.append(run_variant(n, state, args.steps, v))
        print(report(rows[-1:]), flush=True)
    print(report(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
