"""Benchmark figures from a work-precision study: ``python -m angio_sweep.bench.studies``.

Prints, from ``results/wp-tumour/workprecision.nc`` (or ``--data``):

1. per grid, the compute time at which each method reaches a field error of
   1e-2 and 1e-3 (``--targets``), interpolated in log-log along the method's
   work-precision line (its cheapest points). The error is the time error
   against the same-grid reference (the steppers differ in time stepping; at
   one grid the spatial error is common to all of them); ``--total`` uses the
   total error against the study's reference instead;
2. the ratio of the fastest method to py-pde's best stock solver at equal
   error, per grid and target;
3. on grids where py-pde's explicit Euler was not run (too slow), a lower
   bound of its cost: whatever dt it is given, it needs at least t / dt_max
   field steps (dt_max its stability limit at H = 1), each timed on a short run
   (``--lower-bound-grids``);
4. with ``--fine`` (``bench.fine``): the full scene on 1000 x 1000 (dx = 0.05 = a5 / 2) to
   t = 30 with this project's stepper, its time and what made it feasible
   (the support of H, the implicit region, CG iterations), and how much it
   differs from the 512 x 512 run at the same dt. ``--fine-t-end`` runs a
   shorter time and extrapolates, said as such in the output.

Not a timed test: absolute times on a shared 2-core machine are noisy (+-50 %).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..analysis.workprecision import TABLE_NAME, pareto_front, read_table, rows_where, time_at_error, value_at
from ..api import resolve_scene
from ..config.steppers import explicit_dt_limit
from ..sweep.folder import ANALYSIS_DIR
from .fine import fine_run, report_fine

DEFAULT_DATA = Path("results") / "wp-tumour" / ANALYSIS_DIR / TABLE_NAME


def _methods_on(table, grid: str) -> list[str]:
    rows = np.intersect1d(rows_where(table, role="method"), rows_where(table, grid=grid))
    return list(dict.fromkeys(str(m) for m in table["method"].values[rows]))


def _is_pypde(table, method: str) -> bool:
    rows = rows_where(table, method=method)
    return bool(rows.size) and str(table["stepper"].values[rows[0]]) == "pypde"


def cost_of(table, rows, t: float, cost: str = "wall") -> np.ndarray:
    """Wall-clock compute time to t, or (``cost = "cpu"``) the run's CPU time where the run ends at t."""
    rows = np.asarray(rows, dtype=np.int64)
    if cost == "wall":
        return value_at(table, "compute_time", rows, t)
    if "cpu_time" not in table:  # tables written before CPU time was recorded
        return np.full(rows.shape, np.nan)
    cpu = table["cpu_time"].values[rows].astype(float)
    return np.where(np.abs(table["t_end"].values[rows] - t) <= 1e-9 * max(1.0, t), cpu, np.nan)


def method_times(table, grid: str, measure: str, t: float, targets, total: bool = False, cost: str = "wall") -> dict:
    """{method: {target: (compute time, flag)}} on one grid (flags as ``time_at_error``)."""
    name = measure if total else f"{measure}_grid"
    out = {}
    for method in _methods_on(table, grid):
        rows = np.intersect1d(rows_where(table, role="method", method=method), rows_where(table, grid=grid))
        rows = rows[table["status"].values[rows] == "completed"]
        costs = cost_of(table, rows, t, cost)
        err = value_at(table, name, rows, t)
        out[method] = {target: time_at_error(costs, err, target) for target in targets}
        out[method]["_best"] = float(np.nanmin(err)) if np.any(np.isfinite(err)) else np.nan
        out[method]["_failed"] = int(
            np.count_nonzero(
                table["status"].values[
                    np.intersect1d(rows_where(table, role="method", method=method), rows_where(table, grid=grid))
                ]
                != "completed"
            )
        )
    return out


def ratios(table, times: dict, targets) -> dict:
    """Per target: the fastest method, py-pde's best, and the ratio of their times (with its bound)."""
    out = {}
    for target in targets:
        reached = {m: v[target] for m, v in times.items() if np.isfinite(v[target][0])}
        if not reached:
            out[target] = None
            continue
        fastest = min(reached, key=lambda m: reached[m][0])
        stock = {m: r for m, r in reached.items() if _is_pypde(table, m)}
        best = min(stock, key=lambda m: stock[m][0]) if stock else None
        entry = {"fastest": fastest, "fastest_time": reached[fastest][0], "fastest_flag": reached[fastest][1]}
        if best is not None:
            ratio = stock[best][0] / reached[fastest][0]
            # an upper bound ("<=") on the fastest method's time makes the ratio a lower bound, and vice versa
            bound = (
                ">="
                if reached[fastest][1] == "<=" and stock[best][1] != "<="
                else "<="
                if stock[best][1] == "<=" and reached[fastest][1] != "<="
                else "~"
                if stock[best][1] == reached[fastest][1] == "<="
                else ""
            )
            entry.update(pypde=best, pypde_time=stock[best][0], pypde_flag=stock[best][1], ratio=ratio, bound=bound)
        out[target] = entry
    return out


def _line(table, grid: str, method: str, measure: str, t: float, total: bool, cost: str = "wall"):
    """(cost, error) of a method's completed runs on one grid."""
    name = measure if total else f"{measure}_grid"
    rows = np.intersect1d(rows_where(table, role="method", method=method), rows_where(table, grid=grid))
    rows = rows[table["status"].values[rows] == "completed"]
    return cost_of(table, rows, t, cost), value_at(table, name, rows, t)


def ratios_along(table, grid: str, measure: str, t: float, total: bool = False, cost: str = "wall") -> dict:
    """At each point of each py-pde method's front: its cost over the fastest other method's at that error.

    This is the ratio at equal error where py-pde actually gets, whether or not it reaches the targets.
    """

    methods = _methods_on(table, grid)
    out = {}
    for stock in (m for m in methods if _is_pypde(table, m)):
        costs, err = _line(table, grid, stock, measure, t, total, cost)
        points = []
        for k in pareto_front(costs, err):
            others = {
                m: time_at_error(*_line(table, grid, m, measure, t, total, cost), err[k]) for m in methods if m != stock
            }
            others = {m: v for m, v in others.items() if np.isfinite(v[0])}
            if not others:
                continue
            fastest = min(others, key=lambda m: others[m][0])
            points.append(
                {
                    "error": float(err[k]),
                    "pypde_time": float(costs[k]),
                    "fastest": fastest,
                    "fastest_time": others[fastest][0],
                    "fastest_flag": others[fastest][1],
                    "ratio": float(costs[k] / others[fastest][0]),
                }
            )
        out[stock] = points
    return out


def _fmt_time(value: float, flag: str) -> str:
    if not np.isfinite(value):
        return "not reached"
    return f"{'<= ' if flag == '<=' else ''}{value:.3g} s"


def report_grid(table, grid: str, measure: str, t: float, targets, total: bool, cost: str = "wall") -> tuple[str, dict]:
    times = method_times(table, grid, measure, t, targets, total, cost)
    kind = "total error vs the reference" if total else "time error vs the same-grid reference"
    what = "wall-clock compute time" if cost == "wall" else "CPU time (all threads) of runs ending there"
    lines = [f"-- {grid}: {what} to reach a {measure} {kind} at t = {t:g} --"]
    width = max((len(m) for m in times), default=10)
    for method, v in times.items():
        cells = "  ".join(f"{target:g}: {_fmt_time(*v[target]):>14}" for target in targets)
        extra = f"  (best error {v['_best']:.2g}" + (f"; {v['_failed']} failed run(s)" if v["_failed"] else "") + ")"
        lines.append(f"  {method:<{width}}  {cells}{extra}")
    r = ratios(table, times, targets)
    for target, entry in r.items():
        if entry is None:
            lines.append(f"  error {target:g}: no method reaches it")
        elif "ratio" not in entry:
            lines.append(f"  error {target:g}: fastest {entry['fastest']}; no py-pde stock solver reaches it")
        else:
            lines.append(
                f"  error {target:g}: fastest {entry['fastest']} ({_fmt_time(entry['fastest_time'], entry['fastest_flag'])}),"
                f" py-pde's best {entry['pypde']} ({_fmt_time(entry['pypde_time'], entry['pypde_flag'])}):"
                f" ratio {entry['bound']}{entry['ratio']:.3g}x"
            )
    along = ratios_along(table, grid, measure, t, total, cost)
    for stock, points in along.items():
        for p in points:
            bound = ">= " if p["fastest_flag"] == "<=" else ""
            lines.append(
                f"  at {stock}'s error {p['error']:.3g} ({p['pypde_time']:.3g} s): fastest {p['fastest']} "
                f"{_fmt_time(p['fastest_time'], p['fastest_flag'])}: ratio {bound}{p['ratio']:.3g}x"
            )
    return "\n".join(lines), {
        "times": {m: {str(k): v for k, v in d.items()} for m, d in times.items()},
        "ratios": {str(k): v for k, v in r.items()},
        "along": along,
    }


def euler_lower_bound(n: int, t: float, probe_steps: int = 10) -> dict:
    """Least compute py-pde's explicit Euler needs to reach t on n x n, whatever its dt.

    Its field dt must stay below dt_max (config.explicit_dt_limit at H = 1), so
    it takes at least t / dt_max field steps; their cost is timed on a short
    run at the fewest substeps that pass validation.
    """
    # deferred, start-up: `angio-sweep bench --help` loads no py-pde, scipy and tqdm
    from ..simulation.simulate import run

    config = resolve_scene("tumour", grid={"shape": [n, n]}, time={"t_end": probe_steps * 0.002}, params={"noise": 0.0})
    p = config.params
    dt_max = explicit_dt_limit("euler", config.grid.spacing, p.D, p.M, p.mu)
    substeps = math.ceil(0.002 / dt_max * (1 + 1e-12))
    config = resolve_scene(
        "tumour",
        grid={"shape": [n, n]},
        time={"t_end": probe_steps * 0.002},
        params={"noise": 0.0},
        stepper={"name": "pypde", "solver": "euler", "substeps": substeps},
    )
    ds = run(config)
    per_field_step = float(ds.attrs["solver_time"]) / (probe_steps * substeps)
    return {
        "grid": n,
        "dt_max": dt_max,
        "substeps_at_0.002": substeps,
        "per_field_step": per_field_step,
        "field_steps": t / dt_max,
        "lower_bound": t / dt_max * per_field_step,
        "status": ds.attrs["status"],
    }


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m angio_sweep.bench.studies",
        description="Benchmark figures from a work-precision study's table: the time each "
        "method needs to reach an error, the ratios at equal error, and "
        "(--fine) the 1000 x 1000 run.",
    )
    p.add_argument("--data", default=str(DEFAULT_DATA), help=f"work-precision table (default {DEFAULT_DATA})")
    p.add_argument("--measure", default="field_l2", help="error measure (default field_l2: f, RMS)")
    p.add_argument("--time", type=float, help="error time (default: the study's t_end)")
    p.add_argument(
        "--targets",
        type=float,
        nargs="+",
        default=[1e-2, 1e-3],
        metavar="ERR",
        help="error levels at which to compare the methods (default: 1e-2 1e-3)",
    )
    p.add_argument("--total", action="store_true", help="total error (vs the study's reference) instead of time error")
    p.add_argument("--grids", nargs="+", help="grids to report, e.g. 256x256 (default: all method grids)")
    p.add_argument(
        "--cost",
        choices=["wall", "cpu", "both"],
        default="both",
        help="wall-clock compute time, CPU time of all threads (runs ending at the error time), or both",
    )
    p.add_argument(
        "--vessel-threshold",
        type=float,
        default=0.9,
        help="vessel f < this in the fine-grid comparison (the tumour scene keeps f > 0.63 at mu = 10)",
    )
    p.add_argument(
        "--lower-bound-grids",
        type=int,
        nargs="*",
        default=[512],
        help="grids for py-pde explicit Euler's lower bound (default 512)",
    )
    p.add_argument("--fine", action="store_true", help="run the 1000 x 1000 scene (about half an hour)")
    p.add_argument("--fine-n", type=int, default=1000, metavar="N", help="grid of the --fine run (default 1000)")
    p.add_argument("--fine-t-end", type=float, default=30.0, metavar="T", help="end time of the --fine run")
    p.add_argument("--json", help="also write the figures to this JSON file")
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    figures: dict = {}
    path = Path(args.data)
    if path.is_file():
        table = read_table(path)
        t = float(table["time"].values.max()) if args.time is None else args.time
        print(
            f"== {table.attrs['study']} ({path}): {table.attrs['scene']}, {table.attrs['noise']}; "
            f"reference {table.attrs['reference']} =="
        )
        grids = args.grids or sorted(
            dict.fromkeys(str(g) for g in table["grid"].values[rows_where(table, role="method")]),
            key=lambda g: math.prod(int(v) for v in g.split("x")),
        )
        for grid in grids:
            for cost in ["wall", "cpu"] if args.cost == "both" else [args.cost]:
                text, fig = report_grid(table, grid, args.measure, t, args.targets, args.total, cost)
                print(text, flush=True)
                figures[grid if cost == "wall" else f"{grid} cpu"] = fig
        for n in args.lower_bound_grids:
            lb = euler_lower_bound(n, t)
            figures[f"euler_lower_bound_{n}"] = lb
            line = (
                f"-- py-pde explicit Euler on {n} x {n}: dt_max {lb['dt_max']:.3g} -> at least "
                f"{lb['field_steps']:.3g} field steps to t = {t:g} at {lb['per_field_step'] * 1e3:.2f} ms each: "
                f">= {lb['lower_bound'] / 60:.0f} min whatever its dt (probe {lb['status']})"
            )
            grid = f"{n}x{n}"
            if grid in figures:
                for target, entry in figures[grid]["ratios"].items():
                    if entry:
                        line += (
                            f"\n   error {target}: fastest {entry['fastest']} {entry['fastest_time']:.3g} s -> "
                            f"ratio >= {lb['lower_bound'] / entry['fastest_time']:.0f}x"
                        )
            print(line, flush=True)
    else:
        print(f"(no work-precision table at {path}: run 'angio-sweep study experiments/wp-tumour.toml')")
    if args.fine:
        r = fine_run(args.fine_n, args.fine_t_end, threshold=args.vessel_threshold)
        figures["fine"] = r
        print(report_fine(r), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
