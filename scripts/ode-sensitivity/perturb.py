"""How fast two nearly identical runs separate (issue 9: the ODE model's error stall).

Runs one scene several times in one process (compiled once), each differing from
the base run in one thing only, and saves the cell positions (every 0.01) and f
(every 0.5) of every run to results/ode-sensitivity/<tag>.npz:

  base      the scene as configured
  again     the same configuration a second time (is a run bitwise reproducible?)
  perturb   one initial coordinate (cell 0, y) moved by 1e-9
  half      dt / 2 (with noise kind 'ou' the two share one Brownian path)
  seed1     another seed (another initial draw): the decorrelated level
  dtX       time step X instead (e.g. dt0.0005); gridN: an N x N grid, same cells;
  epsX      cell 0's initial y moved by X instead of 1e-9 (e.g. eps1e-3)

  PYTHONPATH=. python scripts/ode-sensitivity/perturb.py sprouting --M 0 --noise off
  PYTHONPATH=. python scripts/ode-sensitivity/perturb.py tumour --M 0 --noise off --variants base,perturb,half
  PYTHONPATH=. python scripts/ode-sensitivity/perturb.py sprouting --M 0 --noise ou
  PYTHONPATH=. python scripts/ode-sensitivity/perturb.py sprouting --M 1 --noise off --variants base,perturb

Analysis: scripts/ode-sensitivity/analyse.py.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from angio_sweep.api import resolve_scene
from angio_sweep.simulation.inputs import initial_cells, rng_streams
from angio_sweep.simulation.simulate import run

OUT = Path("results/ode-sensitivity")
EPS = 1e-9


def config_for(scene, M, noise, grid, dt, t_end, seed=0, positions=None):
    overrides = {
        "seed": seed,
        "params": {"M": M, "mu": 10.0, "noise": 0.0 if noise == "off" else 1.0},
        "grid": {"shape": [grid, grid]},
        "time": {"dt": dt, "t_end": t_end},
        "output": {"cell_interval": 0.01, "field_interval": 0.5},
    }
    if noise == "ou":
        overrides["noise"] = {"kind": "ou"}
    if positions is not None:
        overrides["cells"] = {"positions": positions.tolist()}
    return resolve_scene(scene, **overrides)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("--M", type=float, default=0.0)
    ap.add_argument("--noise", choices=["off", "ou"], default="off")
    ap.add_argument("--grid", type=int, default=128)
    ap.add_argument("--dt", type=float, default=0.002)
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--variants", default="base,again,perturb,half,seed1")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    stem = f"{args.scene}-M{args.M:g}-noise{args.noise}-{args.grid}"
    base = config_for(args.scene, args.M, args.noise, args.grid, args.dt, args.t_end)
    x0, _ = initial_cells(base, rng_streams(base.seed)[0])
    for variant in args.variants.split(","):
        dt, seed, positions, grid = args.dt, 0, None, args.grid
        if variant == "perturb" or variant.startswith("eps"):
            positions = x0.copy()
            positions[0, 1] += EPS if variant == "perturb" else float(variant[3:])
        elif variant == "half":
            dt = args.dt / 2
        elif variant.startswith("dt"):  # dt0.0005: another dt
            dt = float(variant[2:])
        elif variant.startswith("grid"):  # grid256: another grid, same cells
            grid = int(variant[4:])
        elif variant.startswith("seed"):  # seed1: another initial draw
            seed = int(variant[4:])
        elif variant not in ("base", "again"):
            raise SystemExit(f"unknown variant {variant}")
        config = config_for(args.scene, args.M, args.noise, grid, dt, args.t_end, seed, positions)
        wall = time.perf_counter()
        ds = run(config)
        wall = time.perf_counter() - wall
        assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
        path = OUT / f"{stem}-{variant}.npz"
        np.savez_compressed(
            path,
            cell_time=ds["cell_time"].values,
            position=ds["position"].values,
            polarity=ds["polarity"].values,
            time=ds["time"].values,
            f=ds["f"].values,
            x=ds["x"].values,
            y=ds["y"].values,
            dt=dt,
            seed=seed,
            wall=wall,
        )
        print(f"{path}: {wall:.1f} s", flush=True)


if __name__ == "__main__":
    main()
