"""Work-precision tables shipped with the package, so that ``suggest`` answers before any study has run.

Each shipped table is two files in ``angio_sweep/data/reference/``:

- ``NAME.csv``: the study's ``workprecision.csv`` as the study wrote it (a line
  per run and error time: ``row``, the run's columns, ``time``, the columns
  measured at that time);
- ``NAME.json``: ``format`` (SHIPPED_FORMAT), ``table`` (the CSV's name),
  ``string_columns`` (the CSV columns that hold text), ``attrs`` (the table's
  attributes: study, scene, reference, parameters, the study file's text...)
  and ``provenance``: the study and its file, the commit (and whether its tree
  had uncommitted changes) and package version the runs were computed with,
  the dates they ran, the reference's grid, dt, method and order in space, and
  whether the study is a smoke study (``[study] smoke = true``: its numbers are
  not for conclusions).

``angio-sweep ship-table FOLDER`` writes both from a finished study's folder;
``read_shipped`` reads them back into the same table ``read_table`` returns.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from ...sweep.atomic import write_atomic, write_json_atomic
from ...sweep.runfile import open_netcdf, read_status, run_path
from ..labels import label_table
from .table import FORMAT, rows_where, to_frame

SHIPPED_FORMAT = "angio-sweep shipped work-precision table 1"
SMOKE_WORDS = "not for conclusions"  # what the comments of a smoke study's file say (tables built before the key)


def shipped_dir() -> Path:
    """The folder of the shipped tables (inside the installed package)."""
    return Path(str(resources.files("angio_sweep"))) / "data" / "reference"


def shipped_tables(scene: str | None = None) -> list[Path]:
    """The shipped tables' JSON files (of ``scene``, if given), by name."""
    paths = sorted(shipped_dir().glob("*.json"))
    if scene is None:
        return paths
    return [p for p in paths if json.loads(p.read_text()).get("attrs", {}).get("scene") == scene]


def is_smoke(table: xr.Dataset) -> bool:
    """Whether the table comes from a smoke study: one that checks the pipeline, whose numbers are not for conclusions.

    A study says so by ``[study] smoke = true``; a table built before that key
    existed counts as one if its study file's text says "not for conclusions".
    """
    if "smoke" in table.attrs:
        return bool(int(table.attrs["smoke"]))
    return SMOKE_WORDS in str(table.attrs.get("study_text", "")).lower()


# --- reading ---------------------------------------------------------------------------------


def read_shipped(path) -> xr.Dataset:
    """A shipped table (its JSON file) as the work-precision table it was written from.

    The provenance is in the attributes as ``provenance_json`` (and ``shipped``
    names the JSON file). A ValueError names the file if it is not a shipped table.
    """
    path = Path(path)
    try:
        meta = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not a shipped work-precision table (not JSON: {err})") from None
    if not isinstance(meta, dict) or meta.get("format") != SHIPPED_FORMAT:
        raise ValueError(f"{path}: not a shipped work-precision table (format {SHIPPED_FORMAT!r} expected)")
    for key in ("table", "attrs", "provenance", "string_columns"):
        if key not in meta:
            raise ValueError(f"{path}: key '{key}' missing")
    csv = path.parent / meta["table"]
    strings = meta["string_columns"]  # read as text: a run id of digits only is no number
    frame = pd.read_csv(csv, dtype={name: str for name in strings}, keep_default_na=False, na_values=[""])
    table = _from_frame(frame, strings)
    table.attrs.update(meta["attrs"])
    table.attrs.update(
        format=FORMAT,
        shipped=str(path),
        provenance_json=json.dumps(meta["provenance"], sort_keys=True),
        smoke=int(bool(meta["provenance"].get("smoke", False))),
    )
    return table


def _from_frame(frame: pd.DataFrame, string_columns) -> xr.Dataset:
    """The table from ``to_frame``'s layout: the columns before ``time`` are per row, those after per (row, time)."""
    columns = list(frame.columns)
    split = columns.index("time")
    per_row, per_time = columns[1:split], columns[split + 1 :]
    frame = frame.sort_values(["row", "time"])
    rows = np.unique(frame["row"].to_numpy())
    times = np.unique(frame["time"].to_numpy(float))
    first = frame.drop_duplicates("row").set_index("row").loc[rows]
    data: dict = {}
    for name in per_row:
        values = first[name].to_numpy()
        if name in string_columns:
            values = np.asarray(["" if (isinstance(v, float) and math.isnan(v)) else str(v) for v in values], object)
        data[name] = ("row", values)
    grid = frame.set_index(["row", "time"])
    for name in per_time:
        values = grid[name].unstack("time").reindex(index=rows, columns=times).to_numpy(float)
        data[name] = (("row", "time"), values)
    return label_table(xr.Dataset(data, coords={"row": rows, "time": times}))


# --- writing ---------------------------------------------------------------------------------


def provenance(table: xr.Dataset, folder) -> dict:
    """Where a study table's numbers come from: the study, the reference run, the commit and dates of its runs."""
    folder = Path(folder)
    commits, dirty, versions, started = set(), False, set(), []
    for rid in table["run_id"].values:
        attrs = _run_attrs(run_path(folder, str(rid)))
        if attrs is None:
            continue
        commits.add(str(attrs.get("git_commit", "unknown")))
        dirty |= bool(int(attrs.get("git_dirty", 0)))
        versions.add(str(attrs.get("angio_sweep_version", "unknown")))
        if attrs.get("started"):
            started.append(str(attrs["started"]))
    ref = rows_where(table, role="reference")
    stepper = json.loads(str(table["stepper_json"].values[ref[0]])) if ref.size else {}
    return {
        "study": table.attrs.get("study", ""),
        "study_file": table.attrs.get("study_file", ""),
        "scene": table.attrs.get("scene", ""),
        "description": table.attrs.get("description", ""),
        "commit": ", ".join(sorted(commits)) or "unknown",
        "commit_dirty": dirty,
        "angio_sweep_version": ", ".join(sorted(versions)) or "unknown",
        "dates": _dates(started),
        "reference": {
            "grid": table.attrs.get("reference_grid", ""),
            "dt": float(table.attrs.get("reference_dt", np.nan)),
            "method": stepper.get("name", ""),
            "space_order": int(stepper.get("space_order", 2)),
        },
        "methods": sorted({str(m) for m in table["method"].values[table["role"].values == "method"]}),
        "times": [float(t) for t in table["time"].values],
        "smoke": is_smoke(table),
        "regenerate": f"angio-sweep run {table.attrs.get('study_file', 'FILE')}; angio-sweep ship-table results/{table.attrs.get('study', 'NAME')}",
    }


def _dates(started: list[str]) -> str:
    """The day the runs started ("2026-12-23"), or the first and last day ("2026-12-22 to 2026-12-23")."""
    days = sorted({s[:10] for s in started})
    return "unknown" if not days else days[0] if len(days) == 1 else f"{days[0]} to {days[-1]}"


def _run_attrs(path: Path) -> dict | None:
    if not path.is_file():
        return None
    status = read_status(path) or {}
    with open_netcdf(path, decode_cf=False) as ds:
        keys = ("git_commit", "git_dirty", "angio_sweep_version")
        return {**status, **{k: ds.attrs[k] for k in keys if k in ds.attrs}}


def write_shipped(table: xr.Dataset, prov: dict, out_dir, name: str) -> tuple[Path, Path]:
    """NAME.csv and NAME.json in ``out_dir`` (each written atomically): the shipped form of a study table."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    frame = to_frame(table)
    strings = [k for k in frame.columns if k in table.variables and table[k].dtype.kind in "OUS"]
    attrs = {k: _plain(v) for k, v in table.attrs.items() if k not in ("format", "shipped", "provenance_json")}
    csv = write_atomic(out_dir / f"{name}.csv", lambda p: frame.to_csv(p, index=False))
    meta = {
        "format": SHIPPED_FORMAT,
        "table": csv.name,
        "string_columns": strings,
        "provenance": prov,
        "attrs": attrs,
    }
    return csv, write_json_atomic(out_dir / f"{name}.json", meta)


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value


def provenance_text(table: xr.Dataset) -> str:
    """One line: which shipped table, from which study, commit, dates and reference."""
    p = json.loads(table.attrs["provenance_json"])
    ref = p["reference"]
    dirty = " with uncommitted changes" if p.get("commit_dirty") else ""
    return (
        f"{Path(table.attrs['shipped']).stem} (study {p['study_file'] or p['study']}, run {p['dates']} at commit "
        f"{p['commit'][:12]}{dirty}, angio-sweep {p['angio_sweep_version']}; reference {ref['method']} "
        f"order {ref['space_order']} in space, {ref['grid']}, dt = {ref['dt']:g})"
    )
