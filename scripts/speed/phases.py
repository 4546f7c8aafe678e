"""Per-phase CPU time of one semi-implicit step (tumour scene, hand-stepped like scripts/multigrid/harness.py).

python scripts/speed/phases.py N STATE.npz|none STEPS [--warm T] [--jacobi] [--threaded] [--three-step] [--margin M]
    [--h-tol TOL]

Phases are timed by calling the kernels semi_implicit_step calls, in its order; the
solve is timed again without its iterations (infinite tolerance: the set-up, the
start from the guess and its residual), and its set-up parts (_system, fine
prolongation), one V-cycle and one matrix-vector product on their own, to split
it. Per step, in ms: CPU time (time.process_time) for the serial kernels; wall time with --threaded, which calls the threaded copies (H, the
explicit part and CG; the set-up parts timed on their own stay serial).
"""

from __future__ import annotations

import sys
import time

import numpy as np

sys.path.insert(0, "scripts/multigrid")
from harness import advance, setup  # noqa: E402

from angio_sweep.model import field_kernels as fk  # noqa: E402

T = time.process_time


def main(argv):
    n, state, steps = int(argv[0]), argv[1], int(argv[2])
    warm = float(argv[argv.index("--warm") + 1]) if "--warm" in argv else 0.0
    mg = "--jacobi" not in argv
    threaded = "--threaded" in argv
    global T
    if threaded:
        T = time.perf_counter
    kw = dict(threaded=threaded, initial_guess="three-step" if "--three-step" in argv else "extrapolated")
    if mg:
        kw.update(preconditioner="multigrid", mg_rebuild_every=100, mg_degree=1)
    config, g, c, solver, step, f3, h3 = setup(n=n, state=None if state == "none" else state, **kw)
    c.threaded = threaded  # H on the threads only with --threaded
    if warm:
        w0 = T()
        advance(c, step, f3, h3, int(round(warm / 0.002)))
        print(f"warm-up to t = {warm}: {T() - w0:.1f} s CPU", flush=True)
    advance(c, step, f3, h3, 2)  # compile
    p = config.params
    D, M, mu, dt = p.D, p.M, p.mu, config.time.dt
    he = solver.info["h_explicit"]
    E = np.zeros((0, 0, 0))
    acc = dict.fromkeys(
        [
            "cells.step",
            "update_h",
            "explicit_part",
            "mg_hierarchy",
            "solve(total)",
            "  set-up (0 its)",
            "  system",
            "  fine_prolong",
            "  1 V-cycle",
            "  1 matvec",
            "add_increment+history",
        ],
        0.0,
    )
    its_total = 0
    pre = step.__closure__  # noqa: F841 (the solver's own step is bypassed: its pieces are called below)
    mgp = None
    if mg:
        from angio_sweep.model.multigrid import MultigridPreconditioner

        mgp = MultigridPreconditioner(rebuild_every=100, degree=1)
    from angio_sweep.model.field_kernels import GUESS_DEPTH, GuessHistory

    history = GuessHistory(GUESS_DEPTH[kw["initial_guess"]], g.size)
    n_imp = n_sup = 0
    if "--h-tol" in argv:  # a larger h_tol: a smaller cut-off radius (and support)
        from angio_sweep.model.cells import h_cutoff_radius

        c.radius = h_cutoff_radius(c.a5, c.n_cells, float(argv[argv.index("--h-tol") + 1]))
        c._built_at = None
        c.update_h(h3)
    if "--margin" in argv:
        c.support_margin = float(argv[argv.index("--margin") + 1])
        c._built_at = None
    for k_step in range(steps + 1):
        if k_step == 1:  # the first pass compiles the parts called on their own: not timed
            acc = dict.fromkeys(acc, 0.0)
            its_total = n_imp = n_sup = 0
            builds0 = c.support_builds
        t0 = T()
        explicit_part = fk._explicit_part_threaded if threaded else fk._explicit_part
        b, inv_h, delta, implicit, n_implicit = explicit_part(
            f3, h3, c.n_support, c.n_ring, c.n_halo, c.nb, c.coords, g.inv_dx2, D, M, mu, dt, he, E
        )
        t1 = T()
        acc["explicit_part"] += t1 - t1 + (t1 - t0)
        hier = None
        if mgp is not None:
            hier = mgp.hierarchy(implicit, n_implicit, c.coords, inv_h, dt * mu, g.shape, g.inv_dx2, dt * M * D)
        t2 = T()
        acc["mg_hierarchy"] += t2 - t1
        args = (
            delta,
            b,
            implicit,
            n_implicit,
            c.support,
            c.n_halo,
            c.nb,
            c.coords,
            g.shape,
            g.inv_dx2,
            inv_h,
            dt * M * D,
            dt * mu,
            solver.rtol,
            solver.maxiter,
            history.planes,
            history.order,
        )
        if hier is None:
            its = (fk._solve_implicit_threaded if threaded else fk._solve_implicit)(*args)
        else:
            its, orph = (fk._solve_implicit_mg_threaded if threaded else fk._solve_implicit_mg)(*args, hier)
            mgp.observe(n_implicit, orph, its)
        t3 = T()
        acc["solve(total)"] += t3 - t2
        its_total += its
        fk._add_implicit_increment(f3, delta, implicit, n_implicit, c.coords)
        history.rotate()
        (fk._store_history_threaded if threaded else fk._store_history)(
            delta, c.support, c.n_support, history.planes[history.order[0]]
        )
        t4 = T()
        acc["add_increment+history"] += t4 - t3
        # the solve's parts, again, on their own; first all of it but the iterations (tolerance infinite)
        scratch = delta.copy()
        set_up_args = (scratch, *args[1:13], np.inf, *args[14:])
        t4 = T()
        if hier is None:
            (fk._solve_implicit_threaded if threaded else fk._solve_implicit)(*set_up_args)
        else:
            (fk._solve_implicit_mg_threaded if threaded else fk._solve_implicit_mg)(*set_up_args, hier)
        t4b = T()
        acc["  set-up (0 its)"] += t4b - t4
        t4 = t4b
        s = fk._system(
            delta, b, implicit, n_implicit, c.n_halo, c.nb, c.coords, g.shape, g.inv_dx2, inv_h, dt * M * D, dt * mu
        )
        t5 = T()
        acc["  system"] += t5 - t4
        nbl, n_local, compact, rhs, inv_diag, diag_id, bnorm2 = s
        if hier is not None:
            p0i = np.empty((n_implicit, 8), np.int64)
            p0v = np.empty((n_implicit, 8))
            from angio_sweep.model.multigrid import fine_prolongation

            fine_prolongation(implicit, c.coords, n_implicit, g.shape, hier.shape1, hier.level1_map, p0i, p0v)
            t6 = T()
            acc["  fine_prolong"] += t6 - t5
            nc = hier.row_off[hier.n_levels]
            work = (
                np.empty(n_implicit),
                np.zeros(n_local + 1),
                np.empty(n_implicit),
                np.zeros(nc),
                np.zeros(nc),
                np.zeros(nc),
                np.zeros(nc),
                np.zeros(nc),
                np.empty(max(n_implicit, nc)),
            )
            lap = np.zeros(n_local + 1)
            fine = (lap, nbl, n_local, n_implicit, g.inv_dx2, diag_id, dt * M * D, inv_diag, 10.0)
            z = np.empty(n_implicit)
            t6 = T()
            fk._vcycle(rhs, z, hier, fine, p0i, p0v, work)
            t7 = T()
            acc["  1 V-cycle"] += t7 - t6
        u = np.zeros(n_local + 1)
        u[:n_implicit] = rhs
        ap = np.empty(n_implicit)
        lap = np.zeros(n_local + 1)
        t7 = T()
        fk._apply_local(u, lap, nbl, n_local, n_implicit, g.inv_dx2, diag_id, dt * M * D, ap)
        t8 = T()
        acc["  1 matvec"] += t8 - t7
        c.step(f3)
        t9 = T()
        acc["cells.step"] += t9 - t8
        nsup0, nb0 = c.n_support, c.support_builds
        c.update_h(h3)  # H, and the support with its stencil when the cells have left it
        t10 = T()
        acc["update_h"] += t10 - t9
        if c.support_builds == nb0 and c.support_margin == 0:
            raise RuntimeError("expected a build")
        t11 = T()
        n_imp += n_implicit
        n_sup += c.n_support
    main_phases = ["cells.step", "update_h", "explicit_part", "mg_hierarchy", "solve(total)", "add_increment+history"]
    total = sum(acc[k] for k in main_phases)
    print(
        f"grid {n}^2, {steps} steps from t = {c.steps * dt:.3f}, {'multigrid' if mg else 'jacobi'}: "
        f"support {n_sup / steps:.0f}, implicit {n_imp / steps:.0f}, CG {its_total / steps:.1f} its/step"
        + (f", builds {mgp.builds}, levels {mgp.levels}" if mgp else "")
        + f", support builds {c.support_builds - builds0} (margin {c.support_margin:g})"
    )
    for k, v in acc.items():
        print(
            f"  {k:18s} {v / steps * 1e3:8.3f} ms/step" + ("" if k.startswith(" ") else f"  {100 * v / total:5.1f} %")
        )
    print(
        f"  {'TOTAL':18s} {total / steps * 1e3:8.3f} ms/step -> {total / steps * 15000 / 60:.1f} min {'wall' if threaded else 'CPU'} for 15,000 steps"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
