"""Growth of the difference between two runs saved by perturb.py.

  PYTHONPATH=. python scripts/ode-sensitivity/analyse.py sprouting-M0-noiseoff-128 [more stems]
  PYTHONPATH=. python scripts/ode-sensitivity/analyse.py --plot docs/figures/ode-sensitivity.png STEM...

Per stem, for each variant against base: the cells' RMS distance (sqrt of the mean
over cells of |x_a - x_b|^2) at chosen times, the growth rate lambda (least-squares
slope of log RMS against t while 1e3 x the initial difference < RMS < 1e-2, where the
growth is neither round-off nor saturated), the time the difference reaches 0.1
and 1, the largest jumps (the RMS growing by more than a factor 3 within 0.01
in time, far above exp(lambda 0.01)) with the cell that jumps, and the RMS field
difference at the field snapshots.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

OUT = Path("results/ode-sensitivity")
TIMES = (1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
D_CORE = 12.0
RADII = {"d_core": D_CORE, "d_neutral": 1.5 * D_CORE, "d_adh": 1.534 * D_CORE, "d_reach": 1.834 * D_CORE}


def load(stem, variant):
    path = OUT / f"{stem}-{variant}.npz"
    return dict(np.load(path)) if path.exists() else None


def rms_cells(a, b):
    n = min(len(a["cell_time"]), len(b["cell_time"]))
    ta, tb = a["cell_time"][:n], b["cell_time"][:n]
    assert np.allclose(ta, tb)
    d = np.linalg.norm(a["position"][:n] - b["position"][:n], axis=-1)  # (time, cell)
    return ta, np.sqrt((d**2).mean(axis=1)), d


def growth_rate(t, r, lo, hi=1e-2):
    keep = (r > lo) & (r < hi)
    if keep.sum() < 5:
        return np.nan, np.nan, np.nan
    slope, intercept = np.polyfit(t[keep], np.log(r[keep]), 1)
    return slope, t[keep][0], t[keep][-1]


def first_time(t, r, level):
    above = np.nonzero(r >= level)[0]
    return t[above[0]] if above.size else np.nan


def describe_jump(base, i, cell):
    """Where the jumping cell is at sample i: walls, neighbours (against the g1 radii), f, |q|."""
    x = base["position"][i, cell]
    others = np.delete(base["position"][i], cell, axis=0)
    r = np.linalg.norm(others - x, axis=1)
    j = int(np.argmin(np.abs(r[:, None] - np.array(list(RADII.values()))[None, :]).min(axis=1)))
    radius_gap = {k: float(np.min(np.abs(r - v))) for k, v in RADII.items()}
    nearest_radius = min(radius_gap, key=radius_gap.get)
    q = np.linalg.norm(base["polarity"][i, cell])
    walls = min(x[0] - 0.0, 50.0 - x[0], x[1] + 25.0, 25.0 - x[1])
    return (
        f"cell {cell} at ({x[0]:.2f}, {x[1]:.2f}), wall {walls:.2f} away, nearest cell {r.min():.2f}, "
        f"closest kink: |r - {nearest_radius}| = {radius_gap[nearest_radius]:.3f} (cell {j + (j >= cell)}), |q| = {q:.1f}"
    )


def trail_width(run, threshold=0.5):
    """Vessel area / vessel length (f < threshold) per field snapshot, with the package's metrics."""
    import xarray as xr

    from angio_sweep.analysis.metrics import vessel_area, vessel_length

    f = xr.DataArray(run["f"], dims=("time", "y", "x"), coords={"time": run["time"], "y": run["y"], "x": run["x"]})
    return run["time"], (vessel_area(f, threshold) / vessel_length(f, threshold)).values


def meaningful_until(stem, variant, first="base"):
    """The first times at which (a) the cells' RMS distance of ``first`` and ``variant`` exceeds the trail
    width (vessel area / length, f < 0.5, of base) and (b) their RMS field difference exceeds half the
    field difference between base and another seed (seed1)."""
    base, other, seed1 = load(stem, first), load(stem, variant), load(stem, "seed1")
    if other is None or base is None:
        return
    ft, width = trail_width(base)
    t, r, _ = rms_cells(base, other)
    w_at = np.interp(t, ft[1:], width[1:])
    t_cells = first_time(t[t >= 1], (r / w_at)[t >= 1], 1.0)
    line = (
        f"{stem} {first} vs {variant}: cells' RMS > trail width (area/length: {width[10]:.2f} at t=5, "
        f"{width[20]:.2f} at t=10, {width[-1]:.2f} at t=30) from t = {t_cells:.2f}"
    )
    if seed1 is not None and other["f"].shape == base["f"].shape:
        n = min(len(base["time"]), len(other["time"]), len(seed1["time"]))
        d_var = np.sqrt(((base["f"][:n] - other["f"][:n]) ** 2).mean(axis=(1, 2)))
        d_seed = np.sqrt(((base["f"][:n] - seed1["f"][:n]) ** 2).mean(axis=(1, 2)))
        ratio = d_var[1:] / d_seed[1:]
        line += (
            f"; field RMS > half the seed-to-seed difference from t = "
            f"{first_time(base['time'][1:n], ratio, 0.5):.1f} (ratio at t=10: {ratio[19]:.2f}, t=30: {ratio[-1]:.2f})"
        )
    print(line)


def report(stem):
    base = load(stem, "base")
    if base is None:
        print(f"{stem}: no base run")
        return {}
    print(f"\n## {stem} (base dt = {float(base['dt']):g}, run {float(base['wall']):.0f} s)")
    curves = {}
    for variant in ("again", "perturb", "half", "seed1"):
        other = load(stem, variant)
        if other is None:
            continue
        t, r, d = rms_cells(base, other)
        if variant == "again":
            same = all(np.array_equal(base[k], other[k]) for k in ("position", "polarity", "f"))
            print(
                f"again: bitwise identical = {same}; max |dx| = {np.abs(base['position'] - other['position']).max():.3g}"
            )
            continue
        curves[variant] = (t, r)
        r0 = r[1] if r[0] == 0 else r[0]
        lam, t0, t1 = growth_rate(t, r, max(1e3 * r0, 1e-12))
        at = ", ".join(f"t={tt:g}: {r[np.argmin(np.abs(t - tt))]:.2g}" for tt in TIMES if tt <= t[-1])
        print(f"{variant}: cells RMS {at}")
        i2, i30 = np.argmin(np.abs(t - 2.0)), len(t) - 1
        print(
            f"  growth: x{r[i2] / r0:.3g} over t = 0..2, then rate ln(RMS(t_end) / RMS(2)) / (t_end - 2) = "
            f"{np.log(r[i30] / r[i2]) / (t[i30] - t[i2]):.3f} /time; x{r[i30] / r0:.3g} in all"
        )
        print(
            f"  initial {r0:.2g}; lambda = {lam:.3f} /time (fit t = {t0:.2f}..{t1:.2f}); "
            f"reaches 1e-3 at t = {first_time(t, r, 1e-3):.2f}, 0.1 at {first_time(t, r, 0.1):.2f}, "
            f"1 at {first_time(t, r, 1.0):.2f}"
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = r[1:] / r[:-1]
        jumps = np.nonzero((ratio > 3) & (r[1:] < 1.0) & (r[:-1] > 0))[0]
        if variant != "seed1":
            print(f"  jumps (x3 or more within {t[1] - t[0]:g}, below RMS 1): {len(jumps)}")
            for k in jumps[np.argsort(-ratio[jumps])][:6]:
                cell = int(np.argmax(d[k + 1] - d[k]))
                print(
                    f"    t = {t[k]:.2f} -> {t[k + 1]:.2f}: RMS {r[k]:.2g} -> {r[k + 1]:.2g}; "
                    + describe_jump(base, k, cell)
                )
        n = min(len(base["time"]), len(other["time"]))
        df = np.sqrt(((base["f"][:n] - other["f"][:n]) ** 2).mean(axis=(1, 2)))
        ft = base["time"][:n]
        print(
            "  field RMS difference "
            + ", ".join(
                f"t={tt:g}: {df[np.argmin(np.abs(ft - tt))]:.2g}" for tt in (2, 5, 10, 15, 20, 30) if tt <= ft[-1]
            )
        )
    return curves


def f_at(run, t, point):
    """f at a point from the field snapshot nearest t (bilinear; beyond the outer nodes: the edge value)."""
    from scipy.interpolate import RegularGridInterpolator

    frame = run["f"][np.argmin(np.abs(run["time"] - t))]
    y, x = np.clip(point[1], run["y"][0], run["y"][-1]), np.clip(point[0], run["x"][0], run["x"][-1])
    return float(RegularGridInterpolator((run["y"], run["x"]), frame)([y, x])[0])


def trace(stem, variant, cell, t0, t1, every=0.25):
    """One cell in base and variant over [t0, t1]: distance, positions, speeds, f near it, nearest cell."""
    base, other = load(stem, "base"), load(stem, variant)
    t, _, d = rms_cells(base, other)
    print(f"\n## {stem}: cell {cell}, base against {variant}")
    for tt in np.arange(t0, t1 + 1e-9, every):
        i = int(np.clip(np.argmin(np.abs(t - tt)), 1, len(t) - 2))
        parts = [f"t={t[i]:.2f} |dx|={d[i, cell]:.3g}"]
        for name, run in (("base", base), (variant, other)):
            x = run["position"][i, cell]
            v = (run["position"][i + 1, cell] - run["position"][i - 1, cell]) / (t[i + 1] - t[i - 1])
            r = np.linalg.norm(np.delete(run["position"][i], cell, axis=0) - x, axis=1)
            parts.append(
                f"{name}: x=({x[0]:.2f}, {x[1]:.2f}) v=({v[0]:.2f}, {v[1]:.2f}) "
                f"f~{f_at(run, t[i], x):.2f} nearest {r.min():.1f}"
            )
        print(" | ".join(parts))


TABLE_TIMES = (1.0, 5.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0)
PAIRS = [
    ("base", "perturb", "y of one cell + 1e-9"),
    ("base", "eps1e-6", "+ 1e-6"),
    ("base", "eps1e-4", "+ 1e-4"),
    ("base", "eps1e-3", "+ 1e-3"),
    ("base", "eps1e-2", "+ 1e-2"),
    ("base", "half", "dt 0.002 vs 0.001"),
    ("half", "dt0.0005", "dt 0.001 vs 0.0005"),
    ("dt0.0005", "dt0.00025", "dt 0.0005 vs 0.00025"),
    ("base", "grid256", "128^2 vs 256^2 (same cells)"),
    ("base", "seed1", "another seed"),
]


def table(stems):
    """Markdown: the cells' RMS distance (and the largest cell's, and the field's RMS difference) per pair."""
    head = (
        ["scene", "pair"]
        + [f"t = {t:g}" for t in TABLE_TIMES]
        + ["cells > 0.4 apart at t = 10 / 30", "f RMS at t = 10 / 30"]
    )
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for stem in stems:
        for a, b, label in PAIRS:
            A, B = load(stem, a), load(stem, b)
            if A is None or B is None:
                continue
            t, r, d = rms_cells(A, B)
            at = [int(np.argmin(np.abs(t - tt))) for tt in TABLE_TIMES]
            split = [int((d[int(np.argmin(np.abs(t - tt)))] > 0.4).sum()) for tt in (10.0, 30.0)]
            field = "-"
            if A["f"].shape == B["f"].shape:
                df = [
                    np.sqrt(((A["f"][k] - B["f"][k]) ** 2).mean())
                    for k in (int(np.argmin(np.abs(A["time"] - 10))), int(np.argmin(np.abs(A["time"] - 30))))
                ]
                field = f"{df[0]:.2g} / {df[1]:.2g}"
            print(
                f"| {stem} | {label} | "
                + " | ".join(f"{r[i]:.2g}" for i in at)
                + f" | {split[0]} / {split[1]} | {field} |"
            )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("stems", nargs="+")
    ap.add_argument("--plot", type=Path)
    ap.add_argument(
        "--trace",
        nargs=4,
        metavar=("VARIANT", "CELL", "T0", "T1"),
        help="follow one cell in base and VARIANT from T0 to T1 (f from the snapshot nearest in time)",
    )
    ap.add_argument("--table", action="store_true", help="print the Markdown table of every pair and stop")
    args = ap.parse_args()
    if args.table:
        table(args.stems)
        return
    if args.trace:
        variant, cell, t0, t1 = args.trace
        for stem in args.stems:
            trace(stem, variant, int(cell), float(t0), float(t1))
        return
    all_curves = {stem: report(stem) for stem in args.stems}
    print()
    for stem in args.stems:
        for variant in ("half", "perturb", "eps1e-6", "eps1e-4", "eps1e-3", "eps1e-2", "grid256"):
            meaningful_until(stem, variant)
        meaningful_until(stem, "dt0.0005", "half")  # dt = 0.001 against 0.0005
        meaningful_until(stem, "dt0.00025", "dt0.0005")
    if args.plot:
        plot(args.plot)


def _pair(stem, a, b):
    A, B = load(stem, a), load(stem, b)
    if A is None or B is None:
        return None
    t, r, _ = rms_cells(A, B)
    return t, np.maximum(r, 1e-16)


def plot(path):
    """Two panels: the sprouting scene (M = 0) for several perturbations and dt pairs; M = 0 against M = 1."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(9.6, 3.9), dpi=100, sharey=True)
    stem = "sprouting-M0-noiseoff-128"
    for k, (variant, label) in enumerate(
        [("perturb", "1e-9"), ("eps1e-6", "1e-6"), ("eps1e-4", "1e-4"), ("eps1e-3", "1e-3"), ("eps1e-2", "1e-2")]
    ):
        curve = _pair(stem, "base", variant)
        if curve:
            left.semilogy(*curve, color=plt.cm.viridis(k / 5), lw=1, label=f"y of one cell + {label}")
    for k, (a, b, label) in enumerate(
        [
            ("base", "half", "dt 0.002 vs 0.001"),
            ("half", "dt0.0005", "dt 0.001 vs 0.0005"),
            ("dt0.0005", "dt0.00025", "dt 0.0005 vs 0.00025"),
        ]
    ):
        curve = _pair(stem, a, b)
        if curve:
            left.semilogy(*curve, "--", color=f"C{k + 1}", lw=1.2, label=label)
    curve = _pair(stem, "base", "seed1")
    if curve:
        left.semilogy(*curve, ":", color="k", lw=1, label="another seed")
    left.axhline(0.4, color="grey", lw=0.8)
    left.text(0.3, 0.45, "trail width (area / length)", fontsize=6, color="grey")
    left.set_title("sprouting, M = 0 (ODE model): perturbations and dt pairs", fontsize=8)
    styles = [
        ("sprouting-M0-noiseoff-128", "C3", "sprouting, M = 0"),
        ("tumour-M0-noiseoff-128", "C1", "tumour, M = 0"),
        ("sprouting-M1-noiseoff-128", "C0", "sprouting, M = 1"),
        ("tumour-M1-noiseoff-128", "C2", "tumour, M = 1"),
    ]
    for stem, colour, label in styles:
        for variant, dashes, what in (("perturb", "-", "+ 1e-9"), ("half", "--", "dt/2")):
            curve = _pair(stem, "base", variant)
            if curve:
                right.semilogy(*curve, dashes, color=colour, lw=1, label=f"{label}: {what}")
    right.axhline(0.4, color="grey", lw=0.8)
    right.set_title("M = 0 against M = 1 (the PDE model)", fontsize=8)
    for ax in (left, right):
        ax.set_xlabel("t (model time unit)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=5.5, loc="lower right")
    left.set_ylabel("cells' RMS distance between two runs")
    left.set_ylim(1e-11, 60)
    fig.suptitle("128 x 128, noise off: how a difference between two runs grows", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
