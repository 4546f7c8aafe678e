"""The README's ensemble table (wide): per t and grid, mean ± s.e. over seeds of vessel area, vessel
length (f < 0.5) and front (leading cell x), and the difference from the reference grid: paired (the
mean of the per-seed differences over the seeds both have, with its standard error; in % of the
reference mean) and unpaired (the difference of the two means, sqrt(se^2 + se_ref^2)). The same numbers as `angio-sweep ensemble`, one row per (t, grid).

  PYTHONPATH=. python scripts/ode-sensitivity/ensemble_table.py results/ensemble-tumour-ode --reference 1000
"""

from __future__ import annotations

import argparse

from angio_sweep.analysis.ensemble import ensemble_table
from angio_sweep.plotting.collection import load_collection

METRICS = {"vessel_area": "area", "vessel_length": "length", "leading_x": "front"}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("folder")
    ap.add_argument("--reference", default="1000")
    ap.add_argument("--times", nargs="+", type=float, default=[10.0, 20.0, 30.0])
    args = ap.parse_args()
    values = load_collection(args.folder).metrics()
    labels = [str(v) for v in values["grid"].values.tolist()]
    reference = values["grid"].values.tolist()[labels.index(args.reference)]
    table = ensemble_table(values, list(METRICS), args.times, by="grid", reference=reference)
    head = ["t", "grid", "n"]
    for short in METRICS.values():
        head += [
            f"{short}: mean ± s.e.",
            f"{short} - {args.reference}²: paired ± s.e. [pairs]",
            f"{short} - {args.reference}²: unpaired ± s.e.",
        ]
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for t in args.times:
        for label in table["grid"].values.tolist():
            rows = [table.sel(metric=m, time=t, grid=label) for m in METRICS]
            n = "/".join(sorted({str(int(r["n"])) for r in rows}))
            cells = [f"{t:g}", f"{label}²", n]
            for r in rows:
                cells.append(f"{float(r['mean']):.4g} ± {float(r['sem']):.2g}")
                if str(label) == args.reference:
                    cells += ["(reference)", ""]
                else:
                    ref_mean = float(r["mean"]) - float(r["difference"])
                    cells.append(
                        f"{float(r['difference_paired']):+.3g} ({100 * float(r['difference_paired']) / ref_mean:+.1f} %)"
                        f" ± {float(r['se_paired']):.2g} [{int(r['n_pairs'])}]"
                    )
                    cells.append(f"{float(r['difference']):+.3g} ± {float(r['se_unpaired']):.2g}")
            print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
