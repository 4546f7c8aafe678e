"""What the cells see: f and grad f at the cell positions, and the velocity error they cause.

    python scripts/cell_view.py REF [RUN ...]

For each snapshot time of REF (the 1000^2 run) and its cell positions:
- ``ref``: bilinear f, grad f from REF's own grid (what the reference cells saw);
- ``interp<N>``: REF's field restricted (linearly) to the nodes of an N^2 grid, then the
  model's bilinear interpolation on that grid: interpolation error alone (exact field);
- each RUN (a coarse run, e.g. with replayed reference paths): its own field at the
  reference positions: field error + interpolation error.
Printed: RMS over cells and times of |delta f|, |delta grad f| and of the velocity change
|delta v| = |-4 phi(f) delta f * (qhat + interactions) - a2 delta grad f| (approx.: the
first term uses |qhat + ...| from the reference velocity).
"""

from __future__ import annotations

import sys

import numpy as np

from angio_sweep.model.cell_kernels import interpolate_field
from angio_sweep.model.cells import GridGeometry, as3d
from angio_sweep.sweep.runfile import read_run

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from grid_error import OUT  # noqa: E402

DOMAIN = [[0.0, 50.0], [-25.0, 25.0]]


def sample(f2, n, xs):
    g = GridGeometry.from_bounds(DOMAIN, [n, n])
    f3 = as3d(np.ascontiguousarray(f2))
    vals = np.empty(len(xs))
    grads = np.empty((len(xs), 2))
    for i, x in enumerate(xs):
        vals[i] = interpolate_field(f3, g.shape, g.lo, g.dx, np.ascontiguousarray(x), grads[i])
    return vals, grads


def restrict(f_ref, n):
    dx = 50.0 / n
    xc = 0.0 + (np.arange(n) + 0.5) * dx
    yc = -25.0 + (np.arange(n) + 0.5) * dx
    return f_ref.interp(x=xc, y=yc).values


def main(ref_name, run_names, times=None, a1=10.0, a2=1.0):
    ref = read_run(OUT / f"{ref_name}.nc")
    runs = {name: read_run(OUT / f"{name}.nc") for name in run_names}
    times = times or [t for t in ref["time"].values if t > 0]
    acc = {}
    for t in times:
        xs = ref["position"].sel(cell_time=t, method="nearest").values
        f_ref = ref["f"].sel(time=t, method="nearest")
        n_ref = f_ref.sizes["x"]
        v0, g0 = sample(f_ref.values, n_ref, xs)
        phi = a1 * np.exp(-4 * v0)
        variants = {f"interp{n}": (restrict(f_ref, n), n) for n in (256, 384, 512)}
        for name, ds in runs.items():
            f = ds["f"].sel(time=t, method="nearest")
            variants[name] = (f.values, f.sizes["x"])
        for name, (f2, n) in variants.items():
            v, g = sample(f2, n, xs)
            df = v - v0
            dg = np.linalg.norm(g - g0, axis=1)
            # |qhat + interaction| ~ 1..2: use 1 for the order of magnitude of the phi term
            dv_phi = np.abs(4 * phi * df)
            dv_hap = a2 * dg
            a = acc.setdefault(name, {"df": [], "dg": [], "dv_phi": [], "dv_hap": [], "f0": [], "g0": []})
            a["df"].append(df)
            a["dg"].append(dg)
            a["dv_phi"].append(dv_phi)
            a["dv_hap"].append(dv_hap)
            a["f0"].append(v0)
            a["g0"].append(np.linalg.norm(g0, axis=1))
    rms = lambda v: float(np.sqrt(np.mean(np.concatenate(v) ** 2)))  # noqa: E731
    a = next(iter(acc.values()))
    print(
        f"reference at the cells: f RMS {rms(a['f0']):.3f}, |grad f| RMS {rms(a['g0']):.3f}, "
        f"phi(f) RMS {rms([10 * np.exp(-4 * x) for x in a['f0']]):.3f}"
    )
    for name, a in acc.items():
        print(
            f"{name:>24}: |df| RMS {rms(a['df']):.2e}  |d grad f| RMS {rms(a['dg']):.2e}  "
            f"|dv| from phi ~{rms(a['dv_phi']):.2e}  from -a2 grad f {rms(a['dv_hap']):.2e}"
        )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
