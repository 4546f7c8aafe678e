"""The paper's qualitative claims (section 4; docs/model.md, section 5), each measured as a number.

``measure_claims(grid, ...)`` runs the paper's scenes at one resolution and
returns a table: claim, measured value(s), what "holds" means, and whether it
holds. ``python -m angio_sweep.analysis.claims --grids 128 256`` prints the table for
each resolution, which is what the README's "Reproducing the paper" section
quotes; ``tests/analysis/test_claims.py`` asserts the outcomes, and that models
with a term switched off (no repulsion, no chemotaxis) fail the claims that term makes.

Each claim's ``criterion`` is one sentence, printed with it. The criteria compare
against the run itself (initial positions, the earlier phase's rate) with a
physical margin (a cell radius, d_core / 2), so that a criterion cannot hold by
the initial condition alone; every time in the table is a saved time of the runs
(their end, and the end of the paper's first phase, t = 2 or t = 1).

Nothing here is tuned towards the paper's pictures: the scenes run with the
paper's parameters (Table 1 and the defaults of docs/model.md, section 4), seed 0.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import xarray as xr

from ..api import resolve_scene, run_configs
from . import metrics

TUMOUR = (50.0, 0.0)
SPREAD_END = 2.0  # the paper's first phase (repulsive spreading) is over by t = 2 (section 4.1, Figs 1, 3)
SPROUT_SPREAD_END = 1.0  # sprouting cells spread within the first time unit (section 4.2, Fig 7)
MU_MARGIN = 0.05  # "more vessel": each mu step adds at least 5 % of the smaller value


@dataclass
class Claim:
    """One claim: ``criterion`` is the one-sentence test, ``holds`` its outcome, ``values`` the numbers."""

    scene: str
    claim: str
    measured: str
    criterion: str
    holds: bool
    values: dict


def _runs(
    scene: str, n: int, t_end: float, model: dict | None, variants: list[dict], out_dir: Path | None, name: str = ""
) -> list[xr.Dataset]:
    """The scene at n x n to ``t_end``, once per entry of ``variants`` (each run's parameters), through the
    sweep runner into ``out_dir``/``name`` (default: the scene; a results folder holds one sweep; None: a
    temporary folder); ``model`` (a changed model, all scenes) overrides the paper's parameters under each
    variant's."""
    configs = [
        resolve_scene(
            scene,
            grid={"shape": [n, n]},
            time={"t_end": t_end},
            output={"field_interval": 1.0, "cell_interval": 0.1},
            params={**(model or {}), **variant},
        )
        for variant in variants
    ]
    with contextlib.ExitStack() as stack:
        root = out_dir if out_dir is not None else Path(stack.enter_context(tempfile.TemporaryDirectory()))
        name = name or scene
        runs = run_configs(
            configs,
            root / name,
            name=f"claims-{name}",
            labels=[" ".join([scene, *(f"{k}={v:g}" for k, v in variant.items())]) for variant in variants],
        )
    for ds in runs:
        if ds.attrs["status"] != "completed":
            raise RuntimeError(f"{scene} at {n} x {n} failed: {ds.attrs['failure_reason']}")
    return runs


def _run(
    scene: str, n: int, t_end: float, model: dict | None = None, params: dict | None = None, out_dir=None, name=""
) -> xr.Dataset:
    """One run of ``_runs``: the scene with ``params`` on top of ``model``."""
    return _runs(scene, n, t_end, model, [params or {}], out_dir, name)[0]


def _end(ds: xr.Dataset) -> float:
    """The run's last saved cell time: the 't_end' every claim compares against (from the data)."""
    return float(ds["cell_time"].values[-1])


def _after(ds: xr.Dataset, t: float, what: str) -> float:
    """The saved cell time nearest to ``t``; an error when the run does not go past it."""
    if _end(ds) <= t:
        raise ValueError(f"{what} needs a run beyond t = {t:g}; this one ends at t = {_end(ds):g}")
    return float(ds["cell_time"].sel(cell_time=t, method="nearest"))


def _at(da: xr.DataArray, t: float) -> float:
    return float(da.sel(cell_time=t, method="nearest"))


def _radius(ds: xr.Dataset) -> float:
    """A cell's radius, d_core / 2, in length units: the margin of the motion claims."""
    return 0.5 * float(ds.attrs["param_d_core"])


def intermediate_fraction(f: xr.DataArray, low: float = 0.1, high: float = 0.9) -> float:
    """Share of the degraded area (f < high) where f is still intermediate (f > low).

    A sharp vessel (f jumps from ~0 to ~1) has a small share; a diffuse one a large
    share. Unit 1.
    """
    degraded = f < high
    n = int(degraded.sum())
    return float(((f > low) & degraded).sum()) / n if n else float("nan")


def collision_claims(n: int, t_end: float, params: dict | None = None, out_dir: Path | None = None) -> list[Claim]:
    ds = _run("collision", n, t_end, params, out_dir=out_dir)
    spread = metrics.mean_pairwise_distance(ds.position)
    t2, te = _after(ds, SPREAD_END, "the collision claims"), _end(ds)
    s0, s2, s_end = _at(spread, 0.0), _at(spread, t2), _at(spread, te)
    early, late = (s2 - s0) / t2, (s_end - s2) / (te - t2)
    return [
        Claim(
            "collision",
            "cells first spread apart by repulsion",
            f"mean pairwise distance {s0:.2f} -> {s2:.2f} at t = {t2:g}",
            f"the mean pairwise distance at t = {t2:g} is at least 5 times its initial value",
            s2 >= 5 * s0,
            {"t0": s0, "t_spread": s2, "t_spread_time": t2},
        ),
        Claim(
            "collision",
            "then drift slowly outwards",
            f"mean pairwise distance {s2:.2f} at t = {t2:g} -> {s_end:.2f} at t = {te:g}: "
            f"{late:.2f} per time unit after t = {t2:g}, {early:.2f} before",
            f"the mean pairwise distance grows from t = {t2:g} to t = {te:g}, at a positive rate under a fifth "
            f"of the first spread's",
            0 < late < 0.2 * early,
            {"t_spread": s2, "t_end": s_end, "late_rate": late, "early_rate": early},
        ),
    ]


def chemotaxis_claims(n: int, t_end: float, params: dict | None = None, out_dir: Path | None = None) -> list[Claim]:
    ds = _run("chemotaxis", n, t_end, params, out_dir=out_dir)
    t2, te = _after(ds, SPREAD_END, "the chemotaxis claim"), _end(ds)
    x = ds.position.sel(axis="x")
    x2, x_end = x.sel(cell_time=t2), x.sel(cell_time=te)
    share = float((x_end > x2).mean())
    mean_gain = float((x_end - x2).mean())
    return [
        Claim(
            "chemotaxis",
            "after the first spread, all cells move towards larger x",
            f"mean x gain {mean_gain:.2f} from t = {t2:g} to {te:g}; {share:.0%} of cells gained x",
            f"every cell has a larger x at t = {te:g} than at t = {t2:g}",
            share == 1.0,
            {"mean_gain": mean_gain, "share": share},
        )
    ]


def sprouting_claims(n: int, t_end: float, params: dict | None = None, out_dir: Path | None = None) -> list[Claim]:
    ode, pde = _runs("sprouting", n, t_end, params, [{"M": 0.0}, {"M": 1.0}], out_dir)
    claims = []
    for label, ds in (("ODE", ode), ("PDE", pde)):
        t1, te = _after(ds, SPROUT_SPREAD_END, "the sprouting claims"), _end(ds)
        mx = metrics.mean_x(ds.position)
        m0, m1, m_end = _at(mx, 0.0), _at(mx, t1), _at(mx, te)
        early, late = (m1 - m0) / t1, (m_end - m1) / (te - t1)
        radius = _radius(ds)
        claims.append(
            Claim(
                "sprouting",
                f"{label}: fast spreading, then slow motion in +x",
                f"mean x {m0:.2f} -> {m1:.2f} (t = {t1:g}) -> {m_end:.2f} (t = {te:g}): "
                f"{early:.2f} per time unit before t = {t1:g}, {late:.2f} after",
                f"mean x gains more than a cell radius (d_core / 2 = {radius:g}) from t = {t1:g} to "
                f"t = {te:g}, at a slower rate than before t = {t1:g}",
                m_end - m1 > radius and late < early,
                {"t0": m0, "t_spread": m1, "t_end": m_end, "early_rate": early, "late_rate": late},
            )
        )
    f_ode, f_pde = ode.f.isel(time=-1), pde.f.isel(time=-1)
    i_ode, i_pde = intermediate_fraction(f_ode), intermediate_fraction(f_pde)
    te_f = float(pde["time"].values[-1])
    claims.append(
        Claim(
            "sprouting",
            "the PDE model gives sharper vessels than the ODE model",
            f"intermediate share of degraded area (0.1 < f < 0.9 within f < 0.9) at t = {te_f:g}: "
            f"ODE {i_ode:.2f}, PDE {i_pde:.2f}; f range ODE [{float(f_ode.min()):.2f}, 1], "
            f"PDE [{float(f_pde.min()):.2f}, {float(f_pde.max()):.2f}]",
            f"at t = {te_f:g} the PDE model's share of intermediate f (0.1 < f < 0.9) in its degraded "
            f"area (f < 0.9) is smaller than the ODE model's",
            i_pde < i_ode,
            {"ode": i_ode, "pde": i_pde},
        )
    )
    te = min(_end(ode), _end(pde))
    diff = metrics.paired_difference(ode.position, pde.position)["position_difference"]
    d_end = diff.sel(cell_time=te, method="nearest")
    radius = _radius(pde)
    claims.append(
        Claim(
            "sprouting",
            "some cells move very differently between M = 0 and M = 1",
            f"|X_ODE - X_PDE| at t = {te:g} (same cells, same noise): median "
            f"{float(d_end.median()):.2f}, max {float(d_end.max()):.2f} length units",
            f"at t = {te:g} some cell is more than a cell radius (d_core / 2 = {radius:g}) away from "
            f"itself in the other model",
            float(d_end.max()) > radius,
            {"median": float(d_end.median()), "max": float(d_end.max())},
        )
    )
    return claims


def tumour_claims(
    n: int, t_end: float, params: dict | None = None, mus=(1.0, 10.0, 100.0), out_dir: Path | None = None
) -> list[Claim]:
    runs = dict(zip(mus, _runs("tumour", n, t_end, params, [{"mu": mu} for mu in mus], out_dir), strict=True))
    claims = []
    ds = runs[10.0]
    te, radius = _end(ds), _radius(ds)
    dist = metrics.mean_distance_to(ds.position, TUMOUR)
    d0, d_end = _at(dist, 0.0), _at(dist, te)
    # the control: the same run (seed, cells, noise) without chemotaxis; cells that leave the wall with
    # their initial +x polarity also get nearer to (50, 0), and only the difference is the tumour's pull
    control = _run(
        "tumour", n, t_end, {**(params or {}), "a3": 0.0}, params={"mu": 10.0}, out_dir=out_dir, name="tumour-control"
    )
    d_control = _at(metrics.mean_distance_to(control.position, TUMOUR), _end(control))
    claims.append(
        Claim(
            "tumour",
            "cells head for (50, 0)",
            f"mean distance to (50, 0) at mu = 10: {d0:.2f} at t = 0 -> {d_end:.2f} at t = {te:g}; "
            f"{d_control:.2f} in the same run without chemotaxis (a3 = 0)",
            f"at mu = 10 the cells' mean distance to (50, 0) at t = {te:g} is more than a cell radius "
            f"(d_core / 2 = {radius:g}) below both its initial value and its value in the same run "
            f"without chemotaxis (a3 = 0, same seed and noise)",
            d0 - d_end > radius and d_control - d_end > radius,
            {"t0": d0, "t_end": d_end, "no_chemotaxis": d_control},
        )
    )
    start, end = ds.position.sel(cell_time=0.0, method="nearest"), ds.position.sel(cell_time=te)
    dx, dy = (end - start).sel(axis="x"), (end - start).sel(axis="y")
    lower_right = int(((dx > radius) & (dy < -radius)).sum())
    claims.append(
        Claim(
            "tumour",
            "some cells go to the lower right (adhesion keeps followers behind a leader)",
            f"{lower_right} of {dx.size} cells moved more than {radius:g} to larger x and more than "
            f"{radius:g} to lower y from t = 0 to t = {te:g} (mu = 10)",
            f"at mu = 10 at least one cell ends more than a cell radius (d_core / 2 = {radius:g}) to "
            f"the right of and below its own initial position",
            lower_right >= 1,
            {"lower_right": lower_right},
        )
    )
    if len(runs) < 3:
        return claims
    tf = float(ds["time"].values[-1])
    area = {mu: float(metrics.vessel_area(r.f.isel(time=-1))) for mu, r in runs.items()}
    deficit = {mu: degraded_amount(r.f.isel(time=-1)) for mu, r in runs.items()}

    def rising(v: dict) -> bool:
        vals = [v[mu] for mu in sorted(v)]
        return all(b > a + MU_MARGIN * abs(a) and b > a for a, b in zip(vals, vals[1:]))

    def not_falling(v: dict) -> bool:
        vals = [v[mu] for mu in sorted(v)]
        return all(b >= a for a, b in zip(vals, vals[1:]))

    claims.append(
        Claim(
            "tumour",
            "a larger mu gives more vessel (mu = 1 least, mu = 100 most)",
            f"at t = {tf:g}: vessel area (f < 0.5): "
            + ", ".join(f"mu {m:g}: {a:.1f}" for m, a in area.items())
            + "; degraded amount int(1 - f): "
            + ", ".join(f"{d:.1f}" for d in deficit.values()),
            f"at t = {tf:g} the degraded amount int(1 - f) rises from mu = 1 to 10 to 100, each step by "
            f"more than {MU_MARGIN:.0%} of the smaller value, and the vessel area (f < 0.5) never falls "
            f"and is larger at mu = 100 than at mu = 1 (it is 0 for every run without a vessel, so "
            f"it alone cannot order them)",
            rising(deficit) and not_falling(area) and area[max(area)] > area[min(area)],
            {"area": area, "deficit": deficit, "time": tf},
        )
    )
    return claims


def degraded_amount(f: xr.DataArray) -> float:
    """int (1 - f) dx dy over the domain, in length unit^2: how much matrix the cells removed."""
    return float((1 - f).sum()) * float(f.x[1] - f.x[0]) * float(f.y[1] - f.y[0])


def measure_claims(n: int, t_end: float = 30.0, params: dict | None = None, out_dir: Path | None = None) -> list[Claim]:
    """Every claim at an n x n grid to ``t_end``; ``params`` override the paper's parameters in every scene
    (e.g. ``{"a3": 0.0}``, a model without chemotaxis, to see which claims it breaks). The runs go through
    the sweep runner into ``out_dir`` (None: a temporary folder per scene), where a second call finds them."""
    return (
        collision_claims(n, t_end, params, out_dir)
        + chemotaxis_claims(n, t_end, params, out_dir)
        + sprouting_claims(n, t_end, params, out_dir)
        + tumour_claims(n, t_end, params, out_dir=out_dir)
    )


DESCRIPTION = (
    "Measure the paper's qualitative claims (section 4) on its scenes, seed 0, at each grid, and "
    "print which hold, with the numbers."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--grids",
        type=int,
        nargs="+",
        default=[128, 256],
        metavar="N",
        help="grid sizes n (n x n on the paper's domain) at which to measure (default: 128 256)",
    )
    parser.add_argument(
        "--t-end",
        type=float,
        default=30.0,
        metavar="T",
        help="end time of every run (default 30, the paper's); must exceed t = 2, the end of the "
        "first phase; the table's times are the runs' saved times",
    )
    parser.add_argument("--json", help="also write the table to this JSON file")
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="keep the runs in this results folder, where a second call reads them back "
        "(default: a temporary folder, removed)",
    )


def command(args: argparse.Namespace) -> int:
    table = {}
    for n in args.grids:
        try:
            claims = measure_claims(n, args.t_end, out_dir=args.out)
        except ValueError as err:  # e.g. --t-end before the end of the paper's first phase
            print(f"error: {err}", file=sys.stderr)
            return 2
        table[n] = [asdict(c) for c in claims]
        print(f"== {n} x {n}, to t = {args.t_end:g}, seed 0 (each claim's times are the runs' saved times) ==")
        for c in claims:
            print(
                f"  [{'holds' if c.holds else 'DOES NOT HOLD'}] {c.scene}: {c.claim}\n      {c.measured} "
                f"(criterion: {c.criterion})"
            )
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
