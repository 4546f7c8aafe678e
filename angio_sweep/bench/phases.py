"""Time per phase of one semi-implicit step of the tumour scene, from a saved state.

    python -m angio_sweep.bench.phases N STATE.npz|none STEPS [--warm T] [--jacobi] [--threaded]
        [--three-step] [--margin M] [--h-tol TOL]

Steps the scene by hand (``bench.stepping``) and, each step, calls the parts of the step
(``model.step_parts``) in the order ``semi_implicit_step`` calls them, timing each: the cells' step, H
(and the support, rebuilt when the cells leave it), the explicit part, the multigrid hierarchy, the solve,
the increment and the guess history. The solve is then timed again in parts on the same system: with an
infinite tolerance (its set-up and the start from the guess, no iterations), ``system``,
``fine_prolongation``, one V-cycle and one matrix-vector product. Per step, in ms: CPU time
(``time.process_time``) of the serial kernels; wall time with ``--threaded`` (the threaded copies of the
explicit part, CG and H; the parts timed on their own stay serial). The first step compiles: not counted.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ..model.cg import GUESS_DEPTH, GuessHistory
from ..model.field_kernels import NO_FORCING
from ..model.multigrid import MultigridPreconditioner
from ..model.stencil import order_of
from ..model.step_parts import apply_system, fine_prolongation, step_parts, system, vcycle, vcycle_operands
from .stepping import load_state, tumour

MAIN_PHASES = ("cells.step", "update_h", "explicit_part", "mg_hierarchy", "solve(total)", "add_increment+history")
SOLVE_PARTS = ("  set-up (0 its)", "  system", "  fine_prolong", "  1 V-cycle", "  1 matvec")
STEPS_TO_T30 = 15_000


def phase_times(run, steps: int, multigrid: bool, threaded: bool, mg_min_points: int | None = None) -> dict:
    """Seconds per phase over ``steps`` steps of ``run`` (a ``stepping.HandStepped``), after one untimed
    step; with the implicit set, support and CG iterations per step. ``mg_min_points``: the smallest
    implicit set multigrid takes (None: the preconditioner's default)."""
    clock = time.perf_counter if threaded else time.process_time
    c, g, solver = run.cells, run.geometry, run.solver
    p, dt = run.config.params, run.config.time.dt
    coef_l2, coef_id = dt * p.M * p.D, dt * p.mu
    h_explicit = solver.info["h_explicit"]
    parts = step_parts(threaded)
    mg_options = {} if mg_min_points is None else {"min_points": mg_min_points}
    mg = MultigridPreconditioner(rebuild_every=100, degree=1, **mg_options) if multigrid else None
    history = GuessHistory(GUESS_DEPTH[solver.initial_guess], g.size)
    acc = dict.fromkeys(MAIN_PHASES + SOLVE_PARTS, 0.0)
    totals = {"cg": 0, "implicit": 0, "support": 0}
    builds0 = c.support_builds
    for k in range(steps + 1):
        if k == 1:  # the first pass compiles the parts called on their own: not timed
            acc = dict.fromkeys(acc, 0.0)
            totals = dict.fromkeys(totals, 0)
            builds0 = c.support_builds
        t0 = clock()
        b, inv_h, delta, implicit, n_implicit = parts.explicit_part(
            run.f3, run.h3, c.n_support, c.n_ring, c.n_halo, c.nb, c.coords, g.inv_dx2, p.D, p.M, p.mu, dt,
            h_explicit, NO_FORCING,
        )  # fmt: skip
        t1 = clock()
        hier = None
        if mg is not None:
            hier = mg.hierarchy(
                implicit, n_implicit, c.coords, inv_h, coef_id, g.shape, g.inv_dx2, coef_l2, order_of(c.nb)
            )
        t2 = clock()
        args = (
            delta, b, implicit, n_implicit, c.support, c.n_halo, c.nb, c.coords, g.shape, g.inv_dx2, inv_h,
            coef_l2, coef_id, solver.rtol, solver.maxiter, history.planes, history.order,
        )  # fmt: skip
        if hier is None:
            its = parts.solve(*args)
        else:
            its, orphans = parts.solve_multigrid(*args, hier)
            mg.observe(n_implicit, orphans, its)
        t3 = clock()
        parts.add_implicit_increment(run.f3, delta, implicit, n_implicit, c.coords)
        history.rotate()
        parts.store_history(delta, c.support, c.n_support, history.planes[history.order[0]])
        t4 = clock()
        acc["explicit_part"] += t1 - t0
        acc["mg_hierarchy"] += t2 - t1
        acc["solve(total)"] += t3 - t2
        acc["add_increment+history"] += t4 - t3
        # the solve's parts, again, on their own: first all of it but the iterations (tolerance infinite)
        set_up = (delta.copy(), *args[1:13], np.inf, *args[14:])
        t5 = clock()
        if hier is None:
            parts.solve(*set_up)
        else:
            parts.solve_multigrid(*set_up, hier)
        t6 = clock()
        acc["  set-up (0 its)"] += t6 - t5
        parts_of_system = system(
            delta, b, implicit, n_implicit, c.n_halo, c.nb, c.coords, g.shape, g.inv_dx2, inv_h, coef_l2, coef_id
        )
        t7 = clock()
        acc["  system"] += t7 - t6
        nbl, n_local, _, rhs, _, diag_id, _ = parts_of_system
        if hier is not None:
            p0_idx, p0_val = np.empty((n_implicit, 8), np.int64), np.empty((n_implicit, 8))
            t8 = clock()
            fine_prolongation(implicit, c.coords, n_implicit, g.shape, hier.shape1, hier.level1_map, p0_idx, p0_val)
            t9 = clock()
            acc["  fine_prolong"] += t9 - t8
            fine, work = vcycle_operands(parts_of_system, n_implicit, g.inv_dx2, coef_l2, hier, 10.0)
            z = np.empty(n_implicit)
            t10 = clock()
            vcycle(rhs, z, hier, fine, p0_idx, p0_val, work)
            acc["  1 V-cycle"] += clock() - t10
        u = np.zeros(n_local + 1)
        u[:n_implicit] = rhs
        ap, lap = np.empty(n_implicit), np.zeros(n_local + 1)
        t11 = clock()
        apply_system(u, lap, nbl, n_local, n_implicit, g.inv_dx2, diag_id, coef_l2, ap)
        t12 = clock()
        acc["  1 matvec"] += t12 - t11
        c.step(run.f3)
        t13 = clock()
        c.update_h(run.h3)  # H, and the support with its stencil when the cells have left it
        acc["cells.step"] += t13 - t12
        acc["update_h"] += clock() - t13
        totals["cg"] += its
        totals["implicit"] += n_implicit
        totals["support"] += c.n_support
    return {
        "seconds": acc,
        "steps": steps,
        "cg_per_step": totals["cg"] / steps,
        "implicit": totals["implicit"] / steps,
        "support": totals["support"] / steps,
        "support_builds": c.support_builds - builds0,
        "mg_builds": mg.builds if mg else 0,
        "mg_levels": mg.levels if mg else 0,
    }


def report(r: dict, n: int, t0: float, multigrid: bool, threaded: bool, margin: float) -> str:
    steps, acc = r["steps"], r["seconds"]
    total = sum(acc[k] for k in MAIN_PHASES)
    lines = [
        f"grid {n}^2, {steps} steps from t = {t0:.3f}, {'multigrid' if multigrid else 'jacobi'}: support "
        f"{r['support']:.0f}, implicit {r['implicit']:.0f}, CG {r['cg_per_step']:.1f} its/step"
        + (f", builds {r['mg_builds']}, levels {r['mg_levels']}" if multigrid else "")
        + f", support builds {r['support_builds']} (margin {margin:g})"
    ]
    for k, v in acc.items():
        share = "" if k.startswith(" ") else f"  {100 * v / total:5.1f} %" if total > 0 else ""
        lines.append(f"  {k:22s} {v / steps * 1e3:8.3f} ms/step{share}")
    lines.append(
        f"  {'TOTAL':22s} {total / steps * 1e3:8.3f} ms/step -> {total / steps * STEPS_TO_T30 / 60:.1f} min "
        f"{'wall' if threaded else 'CPU'} for {STEPS_TO_T30:,} steps (EXTRAPOLATED)"
    )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m angio_sweep.bench.phases", description=__doc__.splitlines()[0])
    parser.add_argument("n", type=int, help="grid n x n")
    parser.add_argument("state", help="a state saved by bench.stepping (on n x n), or 'none' (t = 0)")
    parser.add_argument("steps", type=int)
    parser.add_argument("--warm", type=float, default=0.0, metavar="T", help="step this long first (untimed)")
    parser.add_argument("--jacobi", action="store_true", help="Jacobi-CG (default: multigrid)")
    parser.add_argument("--threaded", action="store_true", help="the threaded kernels, timed by wall clock")
    parser.add_argument("--three-step", action="store_true", help="CG's three-step guess (default: extrapolated)")
    parser.add_argument("--margin", type=float, metavar="M", help="the support's padding (default: the package's)")
    parser.add_argument("--h-tol", type=float, metavar="TOL", help="H's cut-off (default: the configuration's)")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error(f"STEPS must be at least 1, got {args.steps}")
    multigrid = not args.jacobi
    options = {"threaded": args.threaded, "initial_guess": "three-step" if args.three_step else "extrapolated"}
    options["preconditioner"] = "multigrid" if multigrid else "jacobi"
    if multigrid:
        options.update(mg_rebuild_every=100, mg_degree=1)
    stepper = {"h_tol": args.h_tol} if args.h_tol is not None else {}
    run = tumour(args.n, None if args.state == "none" else load_state(args.state), stepper, args.margin, **options)
    run.cells.threaded = args.threaded  # H on the threads only with --threaded
    if args.warm:
        run.advance(int(round(args.warm / run.config.time.dt)))
    run.advance(2)  # compiles the whole step
    t0 = run.t
    r = phase_times(run, args.steps, multigrid, args.threaded)
    print(report(r, args.n, t0, multigrid, args.threaded, run.cells.support_margin))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
