"""How fast two nearly identical runs separate: one scene run several times, each differing in one thing.

    angio-sweep divergence SCENE [--M M] [--noise off|ou] [--grid N] [--dt DT] [--t-end T]
        [--variants base,perturb,half,seed1] [--out DIR]

Variants of the base run (the scene as configured, mu = 10, cells every 0.01, f every 0.5):

    perturb   one initial coordinate (cell 0, y) moved by 1e-9
    epsX      the same coordinate moved by X instead (e.g. eps1e-3)
    half      dt / 2 (with noise kind "ou" the two share one Brownian path)
    dtX       time step X (e.g. dt0.0005)
    gridN     an N x N grid, the same cells
    seedN     another seed (another initial draw): the decorrelated level

Every run goes through the sweep runner into DIR (default ``results/divergence-<scene>-M<M>-noise<noise>-<N>``),
so a second call with more variants computes only the new ones. Per variant against ``base``: the cells' RMS
distance (sqrt of the mean over cells of |x_a - x_b|^2) at chosen times, its growth rate lambda (the
least-squares slope of log RMS against t while 1e3 x the initial difference < RMS < 1e-2, where the growth
is neither round-off nor saturated), the times the distance reaches 1e-3, 0.1 and 1, how many cells are
more than 0.4 (about a trail's width) apart at t = 10 and 30, and the RMS difference of f. Whether a run
repeats bit for bit is ``angio-sweep rerun``'s question.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import xarray as xr

from ..api import resolve_scene, run_configs
from ..config.schema import RunConfig

EPS = 1e-9
TIMES = (1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
APART = 0.4  # length units: about the width of a trail (vessel area / length, f < 0.5) in these scenes


def base_overrides(M: float, noise: str, grid: int, dt: float, t_end: float, seed: int = 0) -> dict:
    overrides: dict = {
        "seed": seed,
        "params": {"M": M, "mu": 10.0, "noise": 0.0 if noise == "off" else 1.0},
        "grid": {"shape": [grid, grid]},
        "time": {"dt": dt, "t_end": t_end},
        "output": {"cell_interval": 0.01, "field_interval": 0.5},
    }
    if noise == "ou":
        overrides["noise"] = {"kind": "ou"}
    return overrides


def variant_config(scene: str, variant: str, M: float, noise: str, grid: int, dt: float, t_end: float) -> RunConfig:
    """The configuration of one variant (see the module docstring); ValueError names an unknown one."""
    from ..simulation.inputs import initial_cells, rng_streams  # deferred: the simulation layer loads numba

    seed, positions = 0, None
    try:
        if variant == "perturb" or variant.startswith("eps"):
            base = resolve_scene(scene, **base_overrides(M, noise, grid, dt, t_end))
            positions, _ = initial_cells(base, rng_streams(base.seed)[0])
            positions[0, 1] += EPS if variant == "perturb" else float(variant[3:])
        elif variant == "half":
            dt = dt / 2
        elif variant.startswith("dt"):
            dt = float(variant[2:])
        elif variant.startswith("grid"):
            grid = int(variant[4:])
        elif variant.startswith("seed"):
            seed = int(variant[4:])
        elif variant != "base":
            raise ValueError
    except ValueError:
        raise ValueError(
            f"unknown variant {variant!r}: expected base, perturb, epsX, half, dtX, gridN or seedN"
        ) from None
    overrides = base_overrides(M, noise, grid, dt, t_end, seed)
    if positions is not None:
        overrides["cells"] = {"positions": positions.tolist()}
    return resolve_scene(scene, **overrides)


def cells_rms(a: xr.Dataset, b: xr.Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, the cells' RMS distance, each cell's distance (time, cell)) over the cell times both share."""
    n = min(a.sizes["cell_time"], b.sizes["cell_time"])
    ta, tb = a["cell_time"].values[:n], b["cell_time"].values[:n]
    if not np.allclose(ta, tb):
        raise ValueError("the two runs record their cells at different times")
    d = np.linalg.norm(a["position"].values[:n] - b["position"].values[:n], axis=-1)
    return ta, np.sqrt((d**2).mean(axis=1)), d


def growth_rate(t: np.ndarray, r: np.ndarray, lo: float, hi: float = 1e-2) -> tuple[float, float, float]:
    """(lambda, first, last time fitted): the slope of log r against t where lo < r < hi (NaN: under 5 points)."""
    keep = (r > lo) & (r < hi)
    if keep.sum() < 5:
        return np.nan, np.nan, np.nan
    slope, _ = np.polyfit(t[keep], np.log(r[keep]), 1)
    return float(slope), float(t[keep][0]), float(t[keep][-1])


def first_time(t: np.ndarray, r: np.ndarray, level: float) -> float:
    """The first time r reaches ``level`` (NaN: never)."""
    above = np.nonzero(r >= level)[0]
    return float(t[above[0]]) if above.size else np.nan


def field_rms(a: xr.Dataset, b: xr.Dataset) -> tuple[np.ndarray, np.ndarray] | None:
    """(times, RMS of f_a - f_b) over the snapshots both share; None for runs on different grids."""
    if a["f"].shape[1:] != b["f"].shape[1:]:
        return None
    n = min(a.sizes["time"], b.sizes["time"])
    df = a["f"].values[:n] - b["f"].values[:n]
    return a["time"].values[:n], np.sqrt((df**2).mean(axis=(1, 2)))


def _nearest(t: np.ndarray, at: float) -> int:
    return int(np.argmin(np.abs(t - at)))


def compare(base: xr.Dataset, other: xr.Dataset, times=TIMES) -> dict:
    """The figures of the module docstring for ``other`` against ``base``."""
    t, r, d = cells_rms(base, other)
    r0 = r[1] if r[0] == 0 and len(r) > 1 else r[0]
    lam, t0, t1 = growth_rate(t, r, max(1e3 * r0, 1e-12))
    out = {
        "initial": float(r0),
        "rms": {tt: float(r[_nearest(t, tt)]) for tt in times if tt <= t[-1]},
        "growth_rate": lam,
        "fit": (t0, t1),
        "reaches": {level: first_time(t, r, level) for level in (1e-3, 0.1, 1.0)},
        "apart": {tt: int((d[_nearest(t, tt)] > APART).sum()) for tt in (10.0, 30.0) if tt <= t[-1]},
    }
    field = field_rms(base, other)
    if field is not None:
        ft, df = field
        out["field_rms"] = {tt: float(df[_nearest(ft, tt)]) for tt in times if tt <= ft[-1]}
    return out


def report(name: str, c: dict) -> str:
    lines = [f"{name}: cells RMS " + ", ".join(f"t={t:g}: {v:.2g}" for t, v in c["rms"].items())]
    lines.append(
        f"  initial {c['initial']:.2g}; lambda = {c['growth_rate']:.3f} /time (fit t = {c['fit'][0]:.2f}.."
        f"{c['fit'][1]:.2f}); reaches 1e-3 at t = {c['reaches'][1e-3]:.2f}, 0.1 at {c['reaches'][0.1]:.2f}, "
        f"1 at {c['reaches'][1.0]:.2f}; cells > {APART:g} apart: "
        + (", ".join(f"{n} at t = {t:g}" for t, n in c["apart"].items()) or "-")
    )
    if "field_rms" in c:
        lines.append("  field RMS difference " + ", ".join(f"t={t:g}: {v:.2g}" for t, v in c["field_rms"].items()))
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", help="a scene name (angio-sweep scenes)")
    parser.add_argument("--M", type=float, default=0.0, help="the Cahn-Hilliard mobility (default 0: the ODE model)")
    parser.add_argument("--noise", choices=["off", "ou"], default="off", help="noise off, or Ornstein-Uhlenbeck")
    parser.add_argument("--grid", type=int, default=128, metavar="N", help="N x N (default 128)")
    parser.add_argument("--dt", type=float, default=0.002, help="the base run's time step (default 0.002)")
    parser.add_argument("--t-end", type=float, default=30.0, metavar="T", help="end time (default 30)")
    parser.add_argument(
        "--variants", default="base,perturb,half,seed1", help="comma-separated (default: base,perturb,half,seed1)"
    )
    parser.add_argument("--out", type=Path, metavar="DIR", help="the results folder (default under results/)")


def command(args: argparse.Namespace) -> int:

    variants = [v for v in args.variants.split(",") if v]
    if "base" not in variants:
        variants.insert(0, "base")
    try:
        configs = [variant_config(args.scene, v, args.M, args.noise, args.grid, args.dt, args.t_end) for v in variants]
    except (ValueError, KeyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    stem = f"divergence-{args.scene}-M{args.M:g}-noise{args.noise}-{args.grid}"
    out = args.out or Path("results") / stem
    runs = dict(zip(variants, run_configs(configs, out, name=stem, labels=variants), strict=True))
    failed = [v for v, ds in runs.items() if ds.attrs["status"] != "completed"]
    if failed:
        print(f"error: {', '.join(failed)} failed: {runs[failed[0]].attrs['failure_reason']}", file=sys.stderr)
        return 1
    print(f"{stem} (runs in {out}):")
    for v in variants[1:]:
        print(report(v, compare(runs["base"], runs[v])), flush=True)
    return 0
