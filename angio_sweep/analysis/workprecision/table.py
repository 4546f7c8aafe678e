"""A work-precision table's format: its file names, selections of rows and values, reading and writing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ...sweep import derived, runfile
from ...sweep.atomic import write_atomic

TABLE_NAME = "workprecision.nc"
CSV_NAME = "workprecision.csv"
TOTAL_NAME = "total-error.md"
TOTAL_LEVELS = (1e-2, 1e-3)
FORMAT = "angio-sweep work-precision table 1"
MUCH_LESS = 0.2  # "the last refinement changes the answer by much less than the errors charted"


def failure_kind(status: str, reason: str) -> str:
    """What a failure was, from the dataset's failure_reason (the detector's wording)."""
    if status == "completed":
        return ""
    text = reason or ""
    if "BudgetExceeded" in text:
        return "budget"
    if "non-finite" in text:
        return "non-finite"
    if "outside [" in text:
        return "band"
    if "energy" in text and "grew past" in text:
        return "energy"
    if "converge" in text or "did not reach" in text:
        return "no convergence"
    return "error"


# --- selections ------------------------------------------------------------------------------


def rows_where(table: xr.Dataset, **equal) -> np.ndarray:
    """Indices of the rows whose columns equal the given values."""
    mask = np.ones(table.sizes["row"], bool)
    for key, value in equal.items():
        mask &= table[key].values == value
    return np.flatnonzero(mask)


def charted_total(table: xr.Dataset) -> np.ndarray:
    """Method rows whose total error is measured: grids coarser than the reference's."""
    mask = (table["role"].values == "method") & (table["points"].values < table.attrs["reference_points"])
    return np.flatnonzero(mask)


def value_at(table: xr.Dataset, name: str, rows, t: float) -> np.ndarray:
    k = int(np.argmin(np.abs(table["time"].values - t)))
    return table[name].values[np.asarray(rows, dtype=np.int64), k]


# --- writing and reading the table -------------------------------------------------------------


def to_frame(table: xr.Dataset):
    """The table as one pandas DataFrame, a line per (row, time)."""
    per_row = [k for k, v in table.data_vars.items() if v.dims == ("row",)]
    per_time = [k for k, v in table.data_vars.items() if v.dims == ("row", "time")]
    frame = table[per_time].to_dataframe().reset_index()
    return frame.merge(table[per_row].to_dataframe().reset_index(), on="row")[["row", *per_row, "time", *per_time]]


def write_table_files(table: xr.Dataset, out_dir, nc_name: str, csv_name: str, frame) -> tuple[Path, Path]:
    """A study table as netCDF and as CSV (``frame(table)``: a DataFrame) in ``out_dir``, each written atomically."""
    out_dir = Path(out_dir)
    # the run files' writer: their encoding (fixed-width strings: variable-length ones can crash HDF5), checksums
    # and attribute digest, so that a damaged table is found when read (``read_table_file``)
    nc = runfile.write_run(table, out_dir / nc_name)
    csv = write_atomic(out_dir / csv_name, lambda p: frame(table).to_csv(p, index=False))
    return nc, csv


def read_table_file(path, fmt: str, what: str) -> xr.Dataset:
    """A study table, loaded; a ValueError naming the file if it is not of format ``fmt``, or a
    ``CorruptFileError`` (a ValueError too) if it is damaged (``derived.read_table``: 'angio-sweep run' on the
    study's file writes it again)."""
    table = derived.read_table(path, f"'angio-sweep run' on the study's experiment file writes the {what} table again")
    if table.attrs.get("format") != fmt:
        raise ValueError(f"{path}: not a {what} table of this version (format {table.attrs.get('format')!r})")
    return table


def write_table(table: xr.Dataset, out_dir) -> tuple[Path, Path]:
    """workprecision.nc and workprecision.csv in ``out_dir``, each written atomically."""
    return write_table_files(table, out_dir, TABLE_NAME, CSV_NAME, to_frame)


def read_table(path) -> xr.Dataset:
    return read_table_file(path, FORMAT, "work-precision")
