"""The paper's qualitative claims (section 4; docs/model.md, section 5), each measured as a number.

``measure_claims(grid, ...)`` runs the paper's scenes at one resolution and
returns a table: claim, measured value(s), what "holds" means, and whether it
holds. ``python -m angio_sweep.analysis.claims --grids 128 256`` prints the table for
each resolution, which is what the README's "Reproducing the paper" section
quotes; ``tests/analysis/test_claims.py`` asserts the claims that hold.

Nothing here is tuned towards the paper's pictures: the scenes run with the
paper's parameters (Table 1 and the defaults of docs/model.md, section 4), seed 0.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass

import numpy as np
import xarray as xr

from . import metrics
from ..api import resolve_scene
from ..model.simulate import run

TUMOUR = (50.0, 0.0)


@dataclass
class Claim:
    scene: str
    claim: str
    measured: str
    criterion: str
    holds: bool
    values: dict


def _run(scene: str, n: int, t_end: float, **overrides) -> xr.Dataset:
    ds = run(resolve_scene(scene, grid={"shape": [n, n]}, time={"t_end": t_end},
                           output={"field_interval": 1.0, "cell_interval": 0.1}, **overrides))
    if ds.attrs["status"] != "completed":
        raise RuntimeError(f"{scene} at {n} x {n} failed: {ds.attrs['failure_reason']}")
    return ds


def _at(da: xr.DataArray, t: float) -> float:
    return float(da.sel(cell_time=t, method="nearest"))


def intermediate_fraction(f: xr.DataArray, low: float = 0.1, high: float = 0.9) -> float:
    """Share of the degraded area (f < high) where f is still intermediate (f > low).

    A sharp vessel (f jumps from ~0 to ~1) has a small share; a diffuse one a large
    share. Unit 1.
    """
    degraded = f < high
    n = int(degraded.sum())
    return float(((f > low) & degraded).sum()) / n if n else float("nan")


def collision_claims(n: int, t_end: float) -> list[Claim]:
    ds = _run("collision", n, t_end)
    spread = metrics.mean_pairwise_distance(ds.position)
    s0, s2, s_end = _at(spread, 0.0), _at(spread, 2.0), _at(spread, t_end)
    return [
        Claim("collision", "cells first spread apart by repulsion",
              f"mean pairwise distance {s0:.2f} -> {s2:.2f} at t = 2", "x5 or more by t = 2",
              s2 > 5 * s0, {"t0": s0, "t2": s2}),
        Claim("collision", "then drift slowly outwards",
              f"mean pairwise distance {s2:.2f} at t = 2 -> {s_end:.2f} at t = {t_end:g}: "
              f"{(s_end - s2) / (t_end - 2):.2f} per time unit after t = 2, {(s2 - s0) / 2:.2f} before",
              "grows after t = 2, at under a fifth of the first spread's rate",
              s2 < s_end and (s_end - s2) / (t_end - 2) < 0.2 * (s2 - s0) / 2,
              {"t2": s2, "t_end": s_end}),
    ]


def chemotaxis_claims(n: int, t_end: float) -> list[Claim]:
    ds = _run("chemotaxis", n, t_end)
    x = ds.position.sel(axis="x")
    x2, x_end = x.sel(cell_time=2.0, method="nearest"), x.isel(cell_time=-1)
    share = float((x_end > x2).mean())
    mean_gain = float((x_end - x2).mean())
    return [Claim("chemotaxis", "after the first spread, all cells move towards larger x",
                  f"mean x gain {mean_gain:.2f} from t = 2 to {t_end:g}; {share:.0%} of cells gained x",
                  "every cell gains x", share == 1.0, {"mean_gain": mean_gain, "share": share})]


def sprouting_claims(n: int, t_end: float) -> list[Claim]:
    ode = _run("sprouting", n, t_end, params={"M": 0.0})
    pde = _run("sprouting", n, t_end, params={"M": 1.0})
    claims = []
    for label, ds in (("ODE", ode), ("PDE", pde)):
        mx = metrics.mean_x(ds.position)
        m1, m20 = _at(mx, 1.0), _at(mx, min(20.0, t_end))
        claims.append(Claim("sprouting", f"{label}: fast spreading, then slow motion in +x",
                            f"mean x {_at(mx, 0.0):.2f} -> {m1:.2f} (t = 1) -> {m20:.2f} (t = 20)",
                            "mean x grows after t = 1", m20 > m1, {"t1": m1, "t20": m20}))
    f_ode, f_pde = ode.f.isel(time=-1), pde.f.isel(time=-1)
    i_ode, i_pde = intermediate_fraction(f_ode), intermediate_fraction(f_pde)
    claims.append(Claim("sprouting", "the PDE model gives sharper vessels than the ODE model",
                        f"intermediate share of degraded area (0.1 < f < 0.9 within f < 0.9): "
                        f"ODE {i_ode:.2f}, PDE {i_pde:.2f}; f range ODE [{float(f_ode.min()):.2f}, 1], "
                        f"PDE [{float(f_pde.min()):.2f}, {float(f_pde.max()):.2f}]",
                        "PDE share < ODE share", i_pde < i_ode, {"ode": i_ode, "pde": i_pde}))
    diff = metrics.paired_difference(ode.position, pde.position)["position_difference"]
    d20 = diff.sel(cell_time=min(20.0, t_end), method="nearest")
    claims.append(Claim("sprouting", "some cells move very differently between M = 0 and M = 1",
                        f"|x_ODE - x_PDE| at t = 20 (same cells, same noise): median {float(d20.median()):.2f}, "
                        f"max {float(d20.max()):.2f} length units",
                        "some cell differs by more than half a cell diameter (d_core / 2 = 6)",
                        float(d20.max()) > 6.0, {"median": float(d20.median()), "max": float(d20.max())}))
    return claims


def tumour_claims(n: int, t_end: float) -> list[Claim]:
    runs = {mu: _run("tumour", n, t_end, params={"mu": mu}) for mu in (1.0, 10.0, 100.0)}
    claims = []
    ds = runs[10.0]
    dist = metrics.mean_distance_to(ds.position, TUMOUR)
    d0, d_end = _at(dist, 0.0), float(dist.isel(cell_time=-1))
    claims.append(Claim("tumour", "cells head for (50, 0)",
                        f"mean distance to (50, 0) at mu = 10: {d0:.1f} -> {d_end:.1f}",
                        "decreases", d_end < d0, {"t0": d0, "t_end": d_end}))
    y_end = ds.position.sel(axis="y").isel(cell_time=-1)
    lower = int((y_end < -2.0).sum())
    claims.append(Claim("tumour", "some cells go to the lower right (adhesion keeps followers behind a leader)",
                        f"{lower} of {y_end.size} cells end at y < -2 (mu = 10)", "at least one",
                        lower >= 1, {"lower": lower}))
    area = {mu: float(metrics.vessel_area(r.f.isel(time=-1))) for mu, r in runs.items()}
    deficit = {mu: degraded_amount(r.f.isel(time=-1)) for mu, r in runs.items()}
    ordered = area[1.0] <= area[10.0] <= area[100.0] and area[100.0] > area[1.0]
    claims.append(Claim("tumour", "a larger mu gives more vessel (mu = 1 least, mu = 100 most) at t = 30",
                        "vessel area (f < 0.5): " + ", ".join(f"mu {m:g}: {a:.1f}" for m, a in area.items())
                        + "; degraded amount int(1 - f): " + ", ".join(f"{d:.1f}" for d in deficit.values()),
                        "area and int(1 - f) non-decreasing in mu, strictly from 1 to 100",
                        ordered and deficit[1.0] < deficit[10.0] < deficit[100.0],
                        {"area": area, "deficit": deficit}))
    return claims


def degraded_amount(f: xr.DataArray) -> float:
    """int (1 - f) dx dy over the domain, in length unit^2: how much matrix the cells removed."""
    return float((1 - f).sum()) * float(f.x[1] - f.x[0]) * float(f.y[1] - f.y[0])


def measure_claims(n: int, t_end: float = 30.0) -> list[Claim]:
    return (collision_claims(n, t_end) + chemotaxis_claims(n, t_end)
            + sprouting_claims(n, t_end) + tumour_claims(n, t_end))


DESCRIPTION = ("Measure the paper's qualitative claims (section 4) on its scenes, seed 0, at each grid, and "
               "print which hold, with the numbers.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--grids", type=int, nargs="+", default=[128, 256], metavar="N",
                        help="grid sizes n (n x n on the paper's domain) at which to measure (default: 128 256)")
    parser.add_argument("--t-end", type=float, default=30.0, metavar="T",
                        help="end time of the scenes' runs (default 30, the paper's)")
    parser.add_argument("--json", help="also write the table to this JSON file")


def command(args: argparse.Namespace) -> int:
    table = {}
    for n in args.grids:
        claims = measure_claims(n, args.t_end)
        table[n] = [asdict(c) for c in claims]
        print(f"== {n} x {n}, t = {args.t_end:g}, seed 0 ==")
        for c in claims:
            print(f"  [{'holds' if c.holds else 'DOES NOT HOLD'}] {c.scene}: {c.claim}\n      {c.measured} "
                  f"(criterion: {c.criterion})")
        sys.stdout.flush()
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(table, fh, indent=2, default=float)
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="angio-sweep claims", description=DESCRIPTION)
    add_arguments(parser)
    return command(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
