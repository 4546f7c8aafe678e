"""Speed benchmark of the simulator: ``angio-sweep bench`` (or ``python -m angio_sweep.bench.model``).

For the ``tumour`` scene (mu = 10, M = 1, dt = 0.002, t = 30: 15,000 steps) on
each grid it prints, side by side:

- this project's semi-implicit stepper: compile time (cold, in a fresh process
  with an empty numba cache; and warm, from the on-disk cache), wall time of
  the whole run including everything, steps per second, and the overhead a
  second run with other parameters adds in the same process;
- the straightforward implementation: py-pde's explicit Euler at its stable
  field dt (20 and 380 substeps per cell step at 256 and 512, from
  first guesses, scaled as dx^4 elsewhere, doubled until stable) with a tracker advancing the cells,
  timed on a short run and extrapolated to 15,000 steps (said in the output);
- the M = 0 model: its wall time against the cost of its parts (cell update,
  H, pointwise field update).

The ratio of the two paths is measured in the same process, which makes it
robust to the machine's noise; absolute times are not.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

from ..api import resolve_scene
from ..simulation.simulate import run
from .goal_costs import command as goal_costs
from .kernel_args import bench_cell_step, bench_step_records
from .kernel_args import report as args_report
from .orders import bench_orders, report, time_order
from .resolved import command as resolved

PAPER_STEPS = 15_000
# first guesses of the stable explicit field dt on the paper's domain (1.3e-4 at 256 blew up: doubled)
MEASURED_STABLE_DT = {256: 1.3e-4, 512: 6.6e-6}


def _tumour(n: int, t_end: float, **overrides):
    return resolve_scene(
        "tumour",
        grid={"shape": [n, n]},
        time={"t_end": t_end},
        params={"mu": 10.0, "M": 1.0, **overrides.pop("params", {})},
        **overrides,
    )


def _timed_run(config):
    t0 = time.perf_counter()
    ds = run(config)
    wall = time.perf_counter() - t0
    a = ds.attrs
    return {
        "status": a["status"],
        "failure": a["failure_reason"],
        "wall": wall,
        "steps": int(a["steps_taken"]),
        "solver": float(a["solver_time"]),
        "tracker": float(a["tracker_time"]),
        "compile": float(a["compile_time"]),
    }


def cold_compile_time(n: int = 32) -> float:
    """Seconds the first tiny run spends compiling, in a fresh process with an empty numba cache."""
    code = (
        "import time; from angio_sweep.bench.model import _tumour; from angio_sweep.simulation.simulate import run;"
        f"c = _tumour({n}, 0.004); t = time.perf_counter(); run(c); print(time.perf_counter() - t)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def baseline_substeps(n: int) -> int:
    if n in MEASURED_STABLE_DT:
        dt_stable = MEASURED_STABLE_DT[n]
    else:  # the explicit limit scales as dx^4
        dt_stable = MEASURED_STABLE_DT[256] * (256 / n) ** 4
    return max(1, math.ceil(0.002 / dt_stable))


def bench_grid(n: int, t_end: float, baseline_steps: int, skip_baseline: bool) -> dict:
    steps = int(round(t_end / 0.002))
    out = {"grid": n, "steps": steps}
    warm = _timed_run(_tumour(n, 0.004))  # loads the cached kernels
    out["warm_compile"] = warm["wall"]
    first = _timed_run(_tumour(n, t_end))
    out["ours"] = first
    out["ours"]["steps_per_s"] = first["steps"] / (first["solver"] + first["tracker"])
    second = _timed_run(_tumour(n, min(t_end, 1.0), params={"mu": 1.0}))
    out["second_run_overhead"] = second["wall"] - second["solver"] - second["tracker"]
    ode = _timed_run(_tumour(n, t_end, params={"M": 0.0}))
    out["ode"] = ode
    if not skip_baseline:
        substeps = baseline_substeps(n)
        short = baseline_steps * 0.002
        base = _timed_run(
            _tumour(
                n, short, stepper={"name": "pypde", "solver": "euler", "substeps": substeps, "allow_unstable": True}
            )
        )
        # the measured limit is a few times the guaranteed one: try it, refine if it blows up
        while base["status"] != "completed" and substeps < 10_000:
            substeps *= 2
            base = _timed_run(
                _tumour(
                    n, short, stepper={"name": "pypde", "solver": "euler", "substeps": substeps, "allow_unstable": True}
                )
            )
        per_step = (base["solver"] + base["tracker"]) / base["steps"]
        base.update(
            substeps=substeps,
            per_step=per_step,
            steps_per_s=1 / per_step,
            extrapolated_wall=base["compile"] + per_step * steps,
        )
        out["baseline"] = base
    return out


REDUCTIONS = ("ode_exact", "h_cutoff", "field_region", "vanishing_terms")


def bench_reductions(n: int, t_end: float) -> list[dict]:
    """Time saved and error cost of each reduction: the run with it off against all on.

    ode_exact is measured on the M = 0 tumour scene (it only acts there), the others
    on the M = 1 scene. The error is max |f_on - f_off| at t_end and the largest
    cell displacement between the two runs.
    """
    rows = []
    for name in REDUCTIONS:
        params = {"M": 0.0} if name == "ode_exact" else {}
        for reductions in ({}, {name: False}):  # load the compiled kernels before timing
            run(_tumour(n, 0.004, params=dict(params), reductions=reductions))
        on = run(_tumour(n, t_end, params=dict(params)))
        off = run(_tumour(n, t_end, params=dict(params), reductions={name: False}))
        rows.append(
            {
                "reduction": name,
                "wall_on": on.attrs["wall_time"],
                "wall_off": off.attrs["wall_time"],
                "field_error": float(abs(on.f.isel(time=-1) - off.f.isel(time=-1)).max()),
                "cell_error": float(abs(on.position.isel(cell_time=-1) - off.position.isel(cell_time=-1)).max()),
            }
        )
    return rows


def _report_reductions(n: int, t_end: float, rows: list[dict]) -> str:
    lines = [f"== reductions, tumour, {n} x {n}, t = {t_end:g} (each turned off alone) =="]
    for r in rows:
        lines.append(
            f"  {r['reduction']:16s} on {r['wall_on']:7.2f} s, off {r['wall_off']:7.2f} s "
            f"(saves {r['wall_off'] - r['wall_on']:6.2f} s, x{r['wall_off'] / r['wall_on']:.1f}); "
            f"costs max |df| {r['field_error']:.1e}, max |dx_cell| {r['cell_error']:.1e}"
        )
    return "\n".join(lines)


def _report(r: dict, cold: float) -> str:
    n, steps, ours, ode = r["grid"], r["steps"], r["ours"], r["ode"]
    lines = [f"== tumour, mu = 10, M = 1, dt = 0.002, {steps} steps, grid {n} x {n} =="]
    lines.append(
        f"  semi-implicit (this project): wall {ours['wall']:.1f} s incl. set-up and output "
        f"[{ours['status']}], {ours['steps_per_s']:.0f} steps/s"
    )
    lines.append(
        f"    compile: {cold:.1f} s cold (empty numba cache, once per machine); "
        f"{r['warm_compile']:.2f} s warm (tiny run loading the cache)"
    )
    lines.append(f"    a second run in the same process (mu = 1) adds {r['second_run_overhead']:.2f} s of overhead")
    parts = ode["solver"] + ode["tracker"]
    lines.append(
        f"  M = 0 (pointwise exact): wall {ode['wall']:.1f} s; cells + H {ode['tracker']:.1f} s, "
        f"field update {ode['solver']:.1f} s, everything else {ode['wall'] - parts:.2f} s"
    )
    if "baseline" in r:
        b = r["baseline"]
        lines.append(
            f"  py-pde explicit Euler, {b['substeps']} substeps per cell step (field dt "
            f"{0.002 / b['substeps']:.3g}): {b['steps_per_s']:.2f} cell steps/s, compile {b['compile']:.1f} s"
        )
        lines.append(
            f"    whole run EXTRAPOLATED from {b['steps']} steps: {b['extrapolated_wall'] / 60:.1f} min [{b['status']}]"
        )
        ours_stepping = ours["solver"] + ours["tracker"]
        lines.append(
            f"  => speed-up at equal steps: {ours['steps_per_s'] / b['steps_per_s']:.0f}x; "
            f"whole run, stepping only (no compilation on either side): "
            f"{b['per_step'] * steps / ours_stepping:.0f}x; "
            f"with each side's compilation (ours cold, {cold:.1f} s): "
            f"{b['extrapolated_wall'] / (ours['wall'] + cold):.0f}x"
        )
    return "\n".join(lines)


DESCRIPTION = (
    "Benchmark the simulator: the tumour scene to t = 30 on 256 x 256 and 512 x 512 with this "
    "project's stepper beside py-pde's explicit Euler (timed on a short run, extrapolated), compile "
    "times, the overhead of a second run, the M = 0 model; or (--reductions) the time and error of "
    "each reduction."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--grids",
        type=int,
        nargs="+",
        default=None,
        metavar="N",
        help="grid sizes n (n x n on the paper's domain) to time (default: 256 512; with --orders 256 384 512)",
    )
    parser.add_argument(
        "--t-end", type=float, default=30.0, metavar="T", help="end time of the timed runs (default 30, the paper's)"
    )
    parser.add_argument(
        "--baseline-steps",
        type=int,
        default=20,
        metavar="STEPS",
        help="cell steps of the timed py-pde run, extrapolated to the whole run (default 20)",
    )
    parser.add_argument("--skip-baseline", action="store_true", help="time this project's stepper only")
    parser.add_argument(
        "--reductions",
        type=float,
        metavar="T_END",
        help="instead: time and error of each reduction on runs to T_END (on the first grid)",
    )
    parser.add_argument("--json", help="also write the figures to this JSON file")
    parser.add_argument(
        "--orders",
        action="store_true",
        help="instead: space order 2 against 4 on the goal scene (noise off) on each of --grids "
        "(default here 256 384 512) to --t-end, in one process: whole run, time per step, "
        "CG iterations, and their ratios",
    )
    parser.add_argument(
        "--time-orders",
        action="store_true",
        help="instead: fourth order in space with stepper.time_order 1 against 2, at dt = 0.002 and 0.004, on the "
        "first of --grids (default 256) to --t-end, in one process: whole run, time per step, CG iterations",
    )
    parser.add_argument(
        "--goal-costs",
        action="store_true",
        help="instead: the cost goals' runs to --t-end at --mu, timed one after the other in one process after the "
        "second-order 256 x 256 baseline, with ratios (default candidates: fourth order on 256, 384, 512 at "
        "dt = 0.002); --json writes the file that `angio-sweep goals --costs` reads",
    )
    parser.add_argument(
        "--candidate",
        action="append",
        metavar="SPEC",
        help="with --goal-costs: a run to time, grid=N,order=2|4,dt=DT,time_order=1|2 with optional "
        "preconditioner=auto|jacobi|multigrid, threads=N, guess=zero|previous|extrapolated|three-step (repeatable)",
    )
    parser.add_argument("--mu", type=float, default=10.0, help="with --goal-costs: the goal case's mu (default 10)")
    parser.add_argument(
        "--kernel-args",
        action="store_true",
        help="instead: the cost of the kernels' argument forms (cell_step packed against "
        "positional; semi_implicit_step's records), in one process",
    )
    res = parser.add_argument_group("resolved run: --resolved")
    res.add_argument(
        "--resolved",
        action="store_true",
        help="instead: 1000 x 1000 over a window of steps (extrapolated, labelled) and the --grids runs "
        "to --t-end, each with the previous code path (Jacobi-CG, support rebuilt every step) "
        "beside the current default, in one process (--grids 0: the window only)",
    )
    res.add_argument(
        "--resolved-steps",
        type=int,
        default=100,
        metavar="STEPS",
        help="steps of the 1000 x 1000 window (default 100; 0: no window)",
    )
    res.add_argument(
        "--state",
        metavar="NPZ",
        help="start the window from this saved state "
        "(python -m angio_sweep.bench.stepping) instead of stepping to --state-t first",
    )
    res.add_argument(
        "--state-t",
        type=float,
        default=2.0,
        metavar="T",
        help="time of the window's starting state when no --state is given (default 2)",
    )
    res.add_argument(
        "--resolved-full",
        action="store_true",
        help="also the whole 1000 x 1000 run to t = 30, with 0.2.0's, 0.3.0's and 0.4.0's stepper "
        "settings and with the current default (long: about 22 min on an idle 2-core machine)",
    )
    res.add_argument(
        "--resolved-threads",
        type=_thread_count,
        nargs="+",
        metavar="N",
        help="with --resolved-full: run the current default once on each of these numba thread counts "
        "(e.g. 1 2: one thread, then two, in one process; the releases' settings run on the last); "
        "default: numba's count",
    )
    res.add_argument("--serial", action="store_true", help="CG on one thread (default: numba's threads)")


def _thread_count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a thread count (an integer >= 1), got {text!r}")
    return value


def command(args: argparse.Namespace) -> int:
    if args.grids is None:
        args.grids = [256, 384, 512] if args.orders else [256] if args.time_orders else [256, 512]
    if args.orders:
        rows = bench_orders(args.grids, args.t_end)
        print(report(rows, args.t_end))
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(rows, fh, indent=2)
        return 0
    if args.time_orders:
        from .orders import bench_time_orders, report_time_orders

        rows = bench_time_orders(args.grids[0] if args.grids else 256, args.t_end)
        print(report_time_orders(rows, args.t_end))
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(rows, fh, indent=2)
        return 0
    if args.goal_costs:
        return goal_costs(args.candidate, args.mu, args.t_end, args.json)
    if args.kernel_args:
        step = time_order(256, 2.0, 2)
        print(args_report(bench_cell_step(), bench_step_records(), step["ms_per_step"]))
        return 0
    if args.resolved:
        return resolved(args)
    if args.reductions:
        rows = bench_reductions(args.grids[0], args.reductions)
        print(_report_reductions(args.grids[0], args.reductions, rows))
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(rows, fh, indent=2)
        return 0
    cold = cold_compile_time()
    results = []
    for n in args.grids:
        r = bench_grid(n, args.t_end, args.baseline_steps, args.skip_baseline)
        results.append(r)
        print(_report(r, cold), flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"cold_compile": cold, "grids": results}, fh, indent=2)
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="angio-sweep bench", description=DESCRIPTION)
    add_arguments(parser)
    return command(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
