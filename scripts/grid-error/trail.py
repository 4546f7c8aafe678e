"""A small analogue of the tumour trails with the cell path prescribed: field error alone.

One cell moves on a straight line at constant speed through a small box; the field
(M, mu, D as given) is solved on grids of several spacings with the project's solver
(via simulate.run with the cell step replaced by the prescribed path). The trail is
measured against the finest grid: max |f - f_ref| and RMS over f_ref < 0.99 on the
coarse nodes, vessel area (f < 0.9) and int (1 - f).

    python scripts/trail.py [M=1] [mu=10] [v=1] [angle=0] [offset=0] [t=2] [dxs=0.195,0.098,0.05,0.025]
"""

from __future__ import annotations

import sys
import time

import numpy as np

from angio_sweep.analysis.metrics import vessel_area
from angio_sweep.api import resolve_scene
from angio_sweep.simulation import simulate

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import deposition_patch  # noqa: E402

L = 6.0  # box [0, L] x [-L/2, L/2]


def run_trail(dx, M, mu, v, angle, offset, t_end, deposition="point", hold=False, a5=0.1, D=1.0, dt=0.002):
    n = int(round(L / dx))
    steps = int(round(t_end / dt))
    d = np.array([np.cos(angle), np.sin(angle)])
    x0 = np.array([1.0, offset]) - d * 0.0
    path = x0 + (0 if hold else v) * dt * np.arange(steps + 1)[:, None] * d
    path = path[:, None, :]
    cfg = resolve_scene(
        "tumour",
        params={"noise": 0.0, "M": M, "mu": mu, "a5": a5, "D": D},
        grid={"domain": [[0.0, L], [-L / 2, L / 2]], "shape": [n, n]},
        cells={"count": 1, "positions": [list(x0)], "polarities": [[1.0, 0.0]]},
        time={"t_end": t_end, "dt": dt},
        output={"field_interval": t_end, "cell_interval": t_end},
    )
    build = simulate.build_cells

    def patched(c, geometry):
        cells = build(c, geometry)
        orig = cells.step

        def step(f3):
            orig(f3)
            cells.x[:] = path[cells.steps]

        cells.step = step
        return cells

    simulate.build_cells = patched
    try:
        with deposition_patch.deposition(deposition):
            t0 = time.perf_counter()
            ds = simulate.run(cfg)
            wall = time.perf_counter() - t0
    finally:
        simulate.build_cells = build
    return ds["f"].isel(time=-1), wall


def measure(f, fr):
    xc, yc = f["x"].values, f["y"].values
    fr_on = fr.interp(x=xc, y=yc).values
    diff = f.values - fr_on
    mask = fr_on < 0.99
    dxa = (xc[1] - xc[0]) * (yc[1] - yc[0])
    dxr = float((fr["x"][1] - fr["x"][0]) * (fr["y"][1] - fr["y"][0]))
    return dict(
        max=np.abs(diff).max(),
        rms=np.sqrt(np.mean(diff[mask] ** 2)),
        area=100 * (float(vessel_area(f, 0.9)) / max(float(vessel_area(fr, 0.9)), 1e-300) - 1),
        mass=100 * (float((1 - f).sum()) * dxa / (float((1 - fr).sum()) * dxr) - 1),
        fmin=float(f.min()),
        fmin_ref=float(fr.min()),
    )


if __name__ == "__main__":
    kw = dict(
        M=1.0,
        mu=10.0,
        v=1.0,
        angle=0.0,
        offset=0.0,
        t=2.0,
        dxs="0.195,0.13,0.098,0.05,0.025",
        dep="point",
        hold=0,
        a5=0.1,
        D=1.0,
        dt=0.002,
    )
    for a in sys.argv[1:]:
        k, val = a.split("=")
        kw[k] = val if k in ("dxs", "dep") else float(val)
    dxs = [float(s) for s in kw["dxs"].split(",")]
    deps = kw["dep"].split(",")
    ref, _ = run_trail(
        dxs[-1],
        kw["M"],
        kw["mu"],
        kw["v"],
        kw["angle"],
        kw["offset"],
        kw["t"],
        "point",
        bool(kw["hold"]),
        kw["a5"],
        kw["D"],
        kw["dt"],
    )
    print(
        f"# {kw}; ref dx {dxs[-1]}: area {float(vessel_area(ref, 0.9)):.4f}, int(1-f) "
        f"{float((1 - ref).sum()) * dxs[-1] ** 2:.4f}, f_min {float(ref.min()):.4f}"
    )
    for dep in deps:
        for dx in dxs[:-1]:
            f, wall = run_trail(
                dx,
                kw["M"],
                kw["mu"],
                kw["v"],
                kw["angle"],
                kw["offset"],
                kw["t"],
                dep,
                bool(kw["hold"]),
                kw["a5"],
                kw["D"],
                kw["dt"],
            )
            m = measure(f, ref)
            print(
                f"dep {dep:>6} dx {dx:.3f}: max {m['max']:.2e} rms(deg) {m['rms']:.2e} area {m['area']:+6.2f}% "
                f"int(1-f) {m['mass']:+6.2f}%  f_min {m['fmin']:.3f} (ref {m['fmin_ref']:.3f})  {wall:.1f}s"
            )
