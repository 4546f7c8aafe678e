"""Offline: a kernel-weighted ('sensed') f and grad f at the cells instead of the point values.

G_w(x_i) = sum_n w(x_n - x_i) g_n / sum_n w(x_n - x_i), g_n the nodal central-difference
gradient (f_n for the value), w = exp(-r/a5) (the cell's own H kernel) or a Gaussian of
width s. Compared between the 1000^2 reference field and the same field restricted to
coarse nodes (interpolation error alone), and against the point value on 1000^2 (how much
the sensed quantity differs from the model's point value: the model change)."""

import sys

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from cell_view import sample, restrict, OUT  # noqa
from angio_sweep.sweep.runfile import read_run


def sensed(f, n, xs, kind, s):
    dx = 50.0 / n
    xc = (np.arange(n) + 0.5) * dx
    yc = -25 + (np.arange(n) + 0.5) * dx
    gx = np.gradient(f, dx, axis=0)
    gy = np.gradient(f, dx, axis=1)
    R = 6 * s
    vals = np.empty(len(xs))
    grads = np.empty((len(xs), 2))
    for m, (x, y) in enumerate(xs):
        i = slice(max(0, int((x - R) / dx)), min(n, int((x + R) / dx) + 2))
        j = slice(max(0, int((y + 25 - R) / dx)), min(n, int((y + 25 + R) / dx) + 2))
        X, Y = np.meshgrid(xc[i], yc[j], indexing="ij")
        r = np.hypot(X - x, Y - y)
        w = np.exp(-r / s) if kind == "exp" else np.exp(-0.5 * (r / s) ** 2)
        w /= w.sum()
        vals[m] = (w * f[i, j]).sum()
        grads[m] = (w * gx[i, j]).sum(), (w * gy[i, j]).sum()
    return vals, grads


ref = read_run(OUT / "ref1000.nc")
times = [t for t in ref["time"].values if t > 0]
acc = {}
for t in times:
    xs = ref["position"].sel(cell_time=t, method="nearest").values
    fr = ref["f"].sel(time=t, method="nearest")
    v0, g0 = sample(fr.values, 1000, xs)
    for kind, s in (("exp", 0.1), ("gauss", 0.2), ("gauss", 0.4), ("gauss", 0.8)):
        vr, gr = sensed(fr.values, 1000, xs, kind, s)
        acc.setdefault((kind, s, "model change (1000^2: sensed - point)"), []).append(np.linalg.norm(gr - g0, axis=1))
        for n in (256, 384):
            v, g = sensed(restrict(fr, n), n, xs, kind, s)
            acc.setdefault((kind, s, f"{n} vs 1000 (same sensing)"), []).append(np.linalg.norm(g - gr, axis=1))
for k, v in acc.items():
    print(f"{k[0]:>5} s={k[1]:.1f} {k[2]:>40}: |d grad f| RMS {np.sqrt(np.mean(np.concatenate(v) ** 2)):.2e}")
