"""How well each of CG's initial guesses predicts the next step's increments, and why.

python scripts/speed/guess.py N STATE.npz|none STEPS [--warm T]

Steps the tumour scene by hand (like scripts/multigrid/harness.py) and keeps every
step's increments f^{n+1} - f^n. For each predictor of field_kernels.GUESS_DEPTH it
prints the relative 2-norm error of its prediction on the implicit set, the points CG
starts from it (mean over the steps): "previous" d^n, "extrapolated" 2 d^n - d^{n-1},
"three-step" d^n + d^{n-1} - d^{n-2}. Then the cells whose velocity changes sign every
step (a cell its drift pushes into a reflecting wall bounces between two positions),
which is the period-2 part that only "three-step" predicts.
"""

from __future__ import annotations

import sys

import numpy as np

sys.path.insert(0, "scripts/multigrid")
from harness import advance, setup  # noqa: E402

PREDICTORS = {
    "previous": lambda d: d[-1],
    "extrapolated": lambda d: 2 * d[-1] - d[-2],
    "three-step": lambda d: d[-1] + d[-2] - d[-3],
}


def main(argv):
    n, state, steps = int(argv[0]), argv[1], int(argv[2])
    warm = float(argv[argv.index("--warm") + 1]) if "--warm" in argv else 0.0
    config, g, c, solver, step, f3, h3 = setup(
        n=n, state=None if state == "none" else state, threaded=True, initial_guess="three-step"
    )
    if warm:
        advance(c, step, f3, h3, int(round(warm / config.time.dt)))
    h_explicit = solver.info["h_explicit"]
    increments, implicit, positions = [], [], [c.x.copy()]
    for _ in range(steps):
        f0 = f3.copy()
        implicit.append(h3 > h_explicit)
        step(f3, h3, c, 0.0)
        increments.append(f3 - f0)
        c.step(f3)
        c.update_h(h3)
        positions.append(c.x.copy())
    print(
        f"{n} x {n}, {steps} steps from t = {(c.steps - steps) * config.time.dt:.3f}; "
        "relative error of the prediction on the implicit set (mean over steps):"
    )
    for name, predict in PREDICTORS.items():
        errors = [
            np.linalg.norm((predict(increments[:k]) - increments[k])[implicit[k]])
            / np.linalg.norm(increments[k][implicit[k]])
            for k in range(3, steps)
        ]
        print(f"  {name:13s} {np.mean(errors):.2e}")
    velocity = np.diff(np.array(positions), axis=0)  # steps x cells x dim
    flips = (np.sign(velocity[1:]) * np.sign(velocity[:-1]) < 0).all(axis=0)  # every step, per cell and axis
    for cell, axis in zip(*np.nonzero(flips)):
        print(
            f"  cell {cell} bounces along axis {axis}: at {c.x[cell]}, {abs(velocity[-1, cell, axis]):.2e} a step "
            f"(domain {config.grid.domain[axis]}, boundary {config.cells.boundary})"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
