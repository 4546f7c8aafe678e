"""Offline: error of f and grad f at the reference cells for interpolants on a coarse grid,
the coarse field being the 1000^2 reference restricted to the coarse nodes (exact nodal values)."""

import sys

import numpy as np
from scipy.interpolate import RectBivariateSpline

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from cell_view import sample, restrict, OUT  # noqa
from angio_sweep.sweep.runfile import read_run

ref = read_run(OUT / "ref1000.nc")
times = [t for t in ref["time"].values if t > 0]
res = {}
for t in times:
    xs = ref["position"].sel(cell_time=t, method="nearest").values
    fr = ref["f"].sel(time=t, method="nearest")
    v0, g0 = sample(fr.values, 1000, xs)
    for n in (256, 384, 512):
        fc = restrict(fr, n)
        dx = 50.0 / n
        xc = (np.arange(n) + 0.5) * dx
        yc = -25 + (np.arange(n) + 0.5) * dx
        v, g = sample(fc, n, xs)
        res.setdefault((n, "bilinear"), []).append((v - v0, np.linalg.norm(g - g0, axis=1)))
        for k in (3, 5):
            sp = RectBivariateSpline(xc, yc, fc, kx=k, ky=k, s=0)
            vs = sp.ev(xs[:, 0], xs[:, 1])
            gs = np.column_stack([sp.ev(xs[:, 0], xs[:, 1], dx=1), sp.ev(xs[:, 0], xs[:, 1], dy=1)])
            res.setdefault((n, f"spline{k}"), []).append((vs - v0, np.linalg.norm(gs - g0, axis=1)))
for key, lst in res.items():
    df = np.concatenate([a for a, b in lst])
    dg = np.concatenate([b for a, b in lst])
    print(f"{key[0]} {key[1]:>9}: |df| RMS {np.sqrt(np.mean(df**2)):.2e}  |d grad f| RMS {np.sqrt(np.mean(dg**2)):.2e}")


def grad_of_bilinear(fc, n, xs):
    dx = 50.0 / n
    out = np.empty((len(xs), 2))
    for m, (x, y) in enumerate(xs):
        s, r = x / dx - 0.5, (y + 25) / dx - 0.5
        i, j = int(np.clip(np.floor(s), 0, n - 2)), int(np.clip(np.floor(r), 0, n - 2))
        tx, ty = np.clip(s - i, 0, 1), np.clip(r - j, 0, 1)
        f00, f10, f01, f11 = fc[i, j], fc[i + 1, j], fc[i, j + 1], fc[i + 1, j + 1]
        out[m, 0] = ((f10 - f00) * (1 - ty) + (f11 - f01) * ty) / dx
        out[m, 1] = ((f01 - f00) * (1 - tx) + (f11 - f10) * tx) / dx
    return out


res2 = {}
for t in times:
    xs = ref["position"].sel(cell_time=t, method="nearest").values
    fr = ref["f"].sel(time=t, method="nearest")
    v0, g0 = sample(fr.values, 1000, xs)
    g0b = grad_of_bilinear(fr.values, 1000, xs)
    res2.setdefault("ref: grad-of-bilinear vs bilinear-of-central on 1000^2", []).append(
        np.linalg.norm(g0b - g0, axis=1)
    )
    for n in (256, 384, 512):
        fc = restrict(fr, n)
        g = grad_of_bilinear(fc, n, xs)
        res2.setdefault(f"{n} grad-of-bilinear vs ref", []).append(np.linalg.norm(g - g0, axis=1))
        res2.setdefault(f"{n} grad-of-bilinear vs ref grad-of-bilinear", []).append(np.linalg.norm(g - g0b, axis=1))
for k, v in res2.items():
    print(f"{k}: |d grad f| RMS {np.sqrt(np.mean(np.concatenate(v) ** 2)):.2e}")
