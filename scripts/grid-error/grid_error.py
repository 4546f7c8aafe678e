"""Issue 9 part 3: where does the 256^2 grid error of the tumour scene come from?

Cached runs of the tumour scene (noise off, seed 0 draw, t_end given) on any grid,
with controlled variants:

- ``paths=<ref run file>``: the cells do not move by eq. 2.1 but replay the
  positions recorded by another run (cell_interval = dt): the field error alone.
- ``hold``: cells never move.
- parameter overrides (M, mu, a2, ...).

Usage (one at a time, NUMBA_NUM_THREADS=1):
    python scripts/grid_error.py run NAME N [key=value ...]
      keys: M, mu, a2, t_end, paths=<NAME of a run>, hold=1, deposition=<kind>
    python scripts/grid_error.py cmp NAME REF [t]
Results are results/disc/NAME.nc.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from angio_sweep.analysis.errors import common_grid
from angio_sweep.analysis.metrics import vessel_area
from angio_sweep.api import resolve_scene
from angio_sweep.simulation import simulate
from angio_sweep.sweep.runfile import read_run, write_run

OUT = Path(__file__).resolve().parent.parent / "results" / "disc"
PARAM_KEYS = {"M", "mu", "a2", "a1", "D", "a5"}


def config_for(n: int, t_end: float = 10.0, cell_interval: float = 0.002, **params):
    p = {"noise": 0.0, **params}
    return resolve_scene(
        "tumour",
        params=p,
        grid={"shape": [n, n]},
        time={"t_end": t_end},
        output={"field_interval": 0.5, "cell_interval": cell_interval},
    )


class _Replay:
    """Wraps CellSystem.step: x^{n+1} from a recorded path (or held still)."""

    def __init__(self, cells, path_x):
        self.cells = cells
        self.path_x = path_x
        orig = cells.step

        def step(f3):
            orig(f3)  # keep q, velocity bookkeeping; then overwrite x
            k = cells.steps
            if path_x is None:
                cells.x[:] = self.x0
            else:
                cells.x[:] = path_x[k]

        self.x0 = cells.x.copy()
        cells.step = step


def run(name: str, n: int, t_end=10.0, paths=None, hold=False, deposition="point", **params):
    OUT.mkdir(parents=True, exist_ok=True)
    target = OUT / f"{name}.nc"
    if target.exists():
        print(f"cached {target}")
        return read_run(target)
    config = config_for(n, t_end=t_end, **params)
    path_x = None
    if paths is not None:
        ref = read_run(OUT / f"{paths}.nc")
        ct = ref["cell_time"].values
        assert np.allclose(np.diff(ct), config.time.dt), "replay needs a run recorded at every step"
        path_x = ref["position"].values
    build = simulate.build_cells

    def patched(cfg, geometry):
        cells = build(cfg, geometry)
        if paths is not None or hold:
            if paths is not None:
                assert np.allclose(cells.x, path_x[0])
            _Replay(cells, path_x)
        return cells

    simulate.build_cells = patched
    try:
        import deposition_patch

        with deposition_patch.deposition(deposition):
            t0 = time.perf_counter()
            ds = simulate.run(config)
            wall = time.perf_counter() - t0
    finally:
        simulate.build_cells = build
    ds.attrs["disc_wall"] = wall
    ds.attrs["disc_variant"] = f"paths={paths} hold={hold} deposition={deposition} params={params}"
    print(f"{name}: status {ds['status'].values if 'status' in ds else ds.attrs.get('status')} wall {wall:.1f} s")
    write_run(ds, target)
    return ds


def compare(ds, ref, t, verbose=True):
    f = ds["f"].sel(time=t, method="nearest")
    fr = ref["f"].sel(time=t, method="nearest")
    a, b = common_grid(f, fr)
    diff = (a - b).values
    mask = b.values < 0.99
    out = {
        "max": float(np.abs(diff).max()),
        "rms_deg": float(np.sqrt(np.mean(diff[mask] ** 2))) if mask.any() else np.nan,
        "area%": 100 * (float(vessel_area(f, 0.9)) / float(vessel_area(fr, 0.9)) - 1),
        "mass": float((1 - f).sum() * np.prod([float(f[d][1] - f[d][0]) for d in ("x", "y")])),
        "mass_ref": float((1 - fr).sum() * np.prod([float(fr[d][1] - fr[d][0]) for d in ("x", "y")])),
    }
    x = ds["position"].sel(cell_time=t, method="nearest").values
    xr_ = ref["position"].sel(cell_time=t, method="nearest").values
    out["cells"] = float(np.sqrt(np.mean(np.sum((x - xr_) ** 2, -1))))
    out["mass%"] = 100 * (out["mass"] / out["mass_ref"] - 1)
    if verbose:
        print(
            f"t={t:g} max {out['max']:.3e} rms_deg {out['rms_deg']:.3e} area {out['area%']:+.2f}% "
            f"int(1-f) {out['mass']:.4f} vs {out['mass_ref']:.4f} ({out['mass%']:+.2f}%) cells {out['cells']:.4f}"
        )
    return out


def _parse(args):
    kw = {}
    for a in args:
        k, v = a.split("=", 1)
        if k in PARAM_KEYS or k == "t_end":
            kw[k] = float(v)
        elif k == "hold":
            kw[k] = bool(int(v))
        else:
            kw[k] = v
    return kw


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "run":
        run(sys.argv[2], int(sys.argv[3]), **_parse(sys.argv[4:]))
    elif cmd == "cmp":
        ds, ref = read_run(OUT / f"{sys.argv[2]}.nc"), read_run(OUT / f"{sys.argv[3]}.nc")
        times = [float(sys.argv[4])] if len(sys.argv) > 4 else [1.0, 5.0, 10.0]
        for t in times:
            compare(ds, ref, t)
