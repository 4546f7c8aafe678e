"""How well each of CG's initial guesses predicts the next step's increments, and why.

    python -m angio_sweep.bench.guess STATE.npz|none STEPS [--n N] [--warm T]

Steps the tumour scene by hand (``bench.stepping``) and keeps every step's increments f^{n+1} - f^n. For
each predictor of ``model.cg.GUESS_DEPTH`` it prints the relative 2-norm error of its prediction on the
implicit set, the points CG starts from it (mean over the steps): "previous" d^n, "extrapolated"
2 d^n - d^{n-1}, "three-step" d^n + d^{n-1} - d^{n-2}. Then the cells whose velocity changes sign every
step (a cell its drift pushes into a reflecting wall bounces between two positions), which is the
period-2 part that only "three-step" predicts.
"""

from __future__ import annotations

import argparse

import numpy as np

from .stepping import load_state, tumour

PREDICTORS = {
    "previous": lambda d: d[-1],
    "extrapolated": lambda d: 2 * d[-1] - d[-2],
    "three-step": lambda d: d[-1] + d[-2] - d[-3],
}


def prediction_errors(run, steps: int) -> tuple[dict[str, float], list[tuple[int, int, np.ndarray, float]]]:
    """Step ``run`` (a ``stepping.HandStepped``) ``steps`` times (at least 4): each predictor's mean relative
    error on the implicit set, and the (cell, axis, position, step length) of the cells that bounce."""
    if steps < 4:
        raise ValueError(f"steps must be at least 4 (the three-step guess needs three earlier steps), got {steps}")
    h_explicit = run.solver.info["h_explicit"]
    increments, implicit, positions = [], [], [run.cells.x.copy()]
    for _ in range(steps):
        f0 = run.f3.copy()
        implicit.append(run.h3 > h_explicit)
        run.advance(1)
        increments.append(run.f3 - f0)
        positions.append(run.cells.x.copy())
    errors = {}
    for name, predict in PREDICTORS.items():
        per_step = [
            np.linalg.norm((predict(increments[:k]) - increments[k])[implicit[k]])
            / np.linalg.norm(increments[k][implicit[k]])
            for k in range(3, steps)
        ]
        errors[name] = float(np.mean(per_step))
    velocity = np.diff(np.array(positions), axis=0)  # steps x cells x dim
    flips = (np.sign(velocity[1:]) * np.sign(velocity[:-1]) < 0).all(axis=0)  # every step, per cell and axis
    bouncing = [
        (int(cell), int(axis), run.cells.x[cell].copy(), float(abs(velocity[-1, cell, axis])))
        for cell, axis in zip(*np.nonzero(flips))
    ]
    return errors, bouncing


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m angio_sweep.bench.guess", description=__doc__.splitlines()[0])
    parser.add_argument("state", help="a state saved by bench.stepping, or 'none' (t = 0)")
    parser.add_argument("steps", type=int)
    parser.add_argument("--n", type=int, default=1000, help="grid n x n when the state is 'none' (default 1000)")
    parser.add_argument("--warm", type=float, default=0.0, metavar="T", help="step this long first (untimed)")
    args = parser.parse_args(argv)
    state = None if args.state == "none" else load_state(args.state)
    n = args.n if state is None else int(state["f"].shape[0])
    run = tumour(n, state, threaded=True, initial_guess="three-step")
    run.advance(int(round(args.warm / run.config.time.dt)))
    t0 = run.t
    try:
        errors, bouncing = prediction_errors(run, args.steps)
    except ValueError as err:
        parser.error(str(err))
    print(f"{n} x {n}, {args.steps} steps from t = {t0:.3f}; relative error of the prediction on the implicit set:")
    for name, error in errors.items():
        print(f"  {name:13s} {error:.2e}")
    config = run.config
    for cell, axis, x, length in bouncing:
        print(
            f"  cell {cell} bounces along axis {axis}: at {x}, {length:.2e} a step "
            f"(domain {config.grid.domain[axis]}, boundary {config.cells.boundary})"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
