"""Ensemble statistics over a replicate dimension (seeds), and differences between ensembles.

Where a model is trajectory-sensitive (the ODE model, M = 0, after t of about 10),
two discretisations of one seed are not expected to agree pointwise; their
ensembles are. Here:

* :func:`replicate_stats`: mean, sample standard deviation (ddof 1), standard error
  of the mean (std / sqrt(n)) and count n over the replicate dim, skipping NaN
  (a run that did not complete);
* :func:`ensemble_differences`: each label of a dim (e.g. the grid) against one
  reference label: the difference of the means with two standard errors, the
  unpaired one, sqrt(se_a^2 + se_ref^2), and the paired one, the standard error
  of the per-replicate differences (only replicates present in both). Paired is
  the right one when the same replicate label means the same draw (a seed gives
  the same initial cells on every grid); it is smaller when the two share
  their replicate-to-replicate variation;
* :func:`ensemble_table`: both for several metrics at several times, from
  metrics over the sweep dims (``Collection.metrics()``), the table behind
  ``angio-sweep ensemble``.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

SEED = "seed"


def replicate_stats(da: xr.DataArray, replicate: str = SEED) -> xr.Dataset:
    """``mean``, ``std`` (ddof 1), ``sem`` (std / sqrt(n)) and ``n`` of ``da`` over ``replicate``, NaN skipped.

    ``std`` and ``sem`` are NaN where fewer than two replicates are present.
    """
    if replicate not in da.dims:
        raise ValueError(f"'{replicate}' is not a dimension of {da.name or 'the data'}: {', '.join(map(str, da.dims))}")
    n = da.count(replicate)
    std = da.std(replicate, ddof=1).where(n > 1)
    return xr.Dataset({"mean": da.mean(replicate), "std": std, "sem": std / np.sqrt(n.where(n > 1)), "n": n})


def ensemble_differences(da: xr.DataArray, dim: str, reference, replicate: str = SEED) -> xr.Dataset:
    """Each label of ``dim`` minus the ``reference`` label, over ``replicate``.

    ``difference``: mean(da) - mean(da at reference); ``se_unpaired``:
    sqrt(sem^2 + sem_ref^2) (the two ensembles independent); ``difference_paired``
    and ``se_paired``: mean and standard error of the per-replicate differences
    over the replicates present in both (``n_pairs``). Where every replicate is
    present in both, ``difference_paired`` equals ``difference``.
    ``relative_difference``: difference / mean(da at reference).
    """
    ref = da.sel({dim: reference}, drop=True)
    stats, ref_stats = replicate_stats(da, replicate), replicate_stats(ref, replicate)
    paired = replicate_stats(da - ref, replicate)
    return xr.Dataset(
        {
            "difference": stats["mean"] - ref_stats["mean"],
            "se_unpaired": np.sqrt(stats["sem"] ** 2 + ref_stats["sem"] ** 2),
            "difference_paired": paired["mean"],
            "se_paired": paired["sem"],
            "n_pairs": paired["n"],
            "relative_difference": (stats["mean"] - ref_stats["mean"]) / ref_stats["mean"],
        }
    )


def _at_time(da: xr.DataArray, t: float) -> xr.DataArray:
    tdim = "time" if "time" in da.dims else "cell_time"
    if tdim not in da.dims:
        return da
    times = da[tdim].values
    i = int(np.argmin(np.abs(times - t)))
    if abs(times[i] - t) > 1e-6 * max(1.0, abs(t)):
        raise ValueError(f"{da.name}: no snapshot at t = {t} (nearest {times[i]:g})")
    return da.isel({tdim: i}, drop=True)


def ensemble_table(
    metrics_ds: xr.Dataset,
    metrics: list[str],
    times: list[float],
    by: str | None = None,
    reference=None,
    replicate: str = SEED,
) -> xr.Dataset:
    """Per metric, time and label of ``by``: replicate statistics, and with ``reference`` the differences.

    Returns a Dataset over (metric, time[, by]) with ``mean``, ``std``, ``sem``, ``n``
    and (with ``reference``) the variables of :func:`ensemble_differences`. Each
    metric is taken at the snapshot equal to each time (its own time dim: ``time``
    for vessel metrics, ``cell_time`` for the cells').
    """
    rows = []
    for name in metrics:
        if name not in metrics_ds:
            raise ValueError(
                f"unknown metric '{name}'; expected one of: {', '.join(sorted(map(str, metrics_ds.data_vars)))}"
            )
        da = metrics_ds[name]
        per_time = []
        for t in times:
            values = _at_time(da, t)
            extra = [d for d in values.dims if d not in (replicate, by)]
            if extra:
                besides = f"'{replicate}'" + (f" and '{by}'" if by else "")
                raise ValueError(
                    f"{name}: dims {extra} besides {besides}; select one label of each first "
                    f"(e.g. values.sel({extra[0]}=...); on the command line --sel {extra[0]}=LABEL)"
                )
            part = replicate_stats(values, replicate)
            if reference is not None:
                part = part.merge(ensemble_differences(values, by, reference, replicate))
            per_time.append(part)
        rows.append(xr.concat(per_time, dim=xr.DataArray(list(times), dims="time", name="time")))
    table = xr.concat(rows, dim=xr.DataArray(list(metrics), dims="metric", name="metric"))
    units = {name: str(metrics_ds[name].attrs.get("units", "")) for name in metrics}
    return table.assign_attrs(
        replicate=replicate, by=by or "", reference="" if reference is None else str(reference), units=repr(units)
    )


def format_table(table: xr.Dataset) -> str:
    """The table as Markdown: one row per metric, time and label."""
    by, has_ref = table.attrs.get("by") or None, "difference" in table
    head = ["metric", "t"] + ([by] if by else []) + ["n", "mean", "s.e."]
    reference = table.attrs.get("reference", "")
    if has_ref:
        head += [f"mean - {by} {reference}", "s.e. (unpaired)", "s.e. (paired)", "relative"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    labels = table[by].values.tolist() if by else [None]
    for metric in table["metric"].values.tolist():
        for t in table["time"].values.tolist():
            for label in labels:
                sel = {"metric": metric, "time": t, **({by: label} if by else {})}
                row = table.sel(sel)
                cells = [metric, f"{t:g}"] + ([str(label)] if by else [])
                cells += [str(int(row["n"])), f"{float(row['mean']):.4g}", f"{float(row['sem']):.2g}"]
                if has_ref and str(label) == reference:
                    cells += ["(reference)", "", "", ""]
                elif has_ref:
                    cells += [
                        f"{float(row['difference']):+.3g}",
                        f"{float(row['se_unpaired']):.2g}",
                        f"{float(row['se_paired']):.2g}",
                        f"{100 * float(row['relative_difference']):+.1f} %",
                    ]
                lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
