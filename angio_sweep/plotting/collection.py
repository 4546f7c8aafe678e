"""The runs of one or more result folders, placed on the sweep's dims: status, files, combined data, metrics.

The dims come from the sweep manifest (``sweep.json``, written by ``angio-sweep
run``) when a single folder has one: the experiment's axes and labels, in its
order. Otherwise (a folder of run files, or several folders pooled, e.g.
``sprouting-ode`` and ``sprouting`` for Fig 8) they are inferred from what
differs between the runs: the model parameters (``param_<name>`` -> ``<name>``),
the VEGF kind (``vegf``), the grid (``grid``) and, last, ``seed``. If two runs
agree on all of them, the dim is ``run`` (the file names).

Files are read eagerly and closed at once, never held open: reopening a file
with variable-length strings while xarray holds another handle on it crashes
HDF5 (pydata/xarray#8289). ``storage`` now writes fixed-width strings, but
result files written before that still have them, and a plot of an old folder
must not take the process down. A figure asks :meth:`Collection.combined` for
the time it shows, so memory holds only what is drawn. (``api.open_sweep``'s
lazy dataset works with the figure functions too, for files that are safe.)
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from ..analysis import metrics
from ..sweep import storage
from .metric_plots import on_points

RUN_DIM = "run"
_INFERRED = {"vegf_kind": "vegf", "grid_shape": "grid", "seed": "seed"}  # attribute -> dim, besides param_*


@dataclass(frozen=True)
class Collection:
    """Where every run of a sweep is and how it ended; its data on demand.

    ``points`` holds ``status`` ("completed", "failed", "missing"),
    ``failure_reason`` and ``run_id`` over the sweep dims (coordinates: the labels).
    """

    points: xr.Dataset
    paths: dict[str, Path]
    headers: dict[str, dict]

    @property
    def dims(self) -> list[str]:
        return list(self.points["status"].dims)

    @property
    def name(self) -> str:
        return str(self.points.attrs.get("name", "sweep"))

    def run_ids(self) -> list[str]:
        """Run ids in sweep order (the last dim fastest), those with a file only."""
        return [rid for rid in self.points["run_id"].values.ravel().tolist() if rid in self.paths]

    def coords_of(self, run_id: str) -> dict:
        """The sweep coordinates {dim: label} of a run."""
        index = np.argwhere(self.points["run_id"].values == run_id)[0]
        return {dim: self.points[dim].values.tolist()[i] for dim, i in zip(self.dims, index)}

    def status(self, run_id: str) -> str:
        return str(self.points["status"].sel(self.coords_of(run_id)).values.item())

    def run_at(self, coords: dict) -> str:
        """The run id at one point of the sweep ('' if the point has no run)."""
        return str(self.points["run_id"].sel(coords).values.item())

    def run(self, run_id: str) -> xr.Dataset:
        """One whole run with its sweep coordinates (a failed run with the snapshots it recorded)."""
        if run_id not in self.paths:
            raise ValueError(f"no run '{run_id}'; runs: {', '.join(self.run_ids())}")
        return storage.read_run(self.paths[run_id]).assign_coords(self.coords_of(run_id))

    def combined(self, time: float | None = None) -> xr.Dataset:
        """f, position and c of the completed runs over the sweep dims, plus ``points``.

        ``time``: only the field snapshot at that time (runs without one get NaN);
        runs that did not complete are NaN throughout. Attributes: those all runs share.
        """
        def part(path: Path) -> xr.Dataset:
            with storage.open_run(path) as ds:
                subset = ds[["f", "position", "c"]]
                if time is not None:
                    subset = subset.reindex(time=[time], method="nearest", tolerance=1e-6 * max(1.0, abs(time)))
                return subset.load()

        return _on_points(self, part).assign(self.points).assign_attrs(name=self.name)

    def metrics(self, threshold: float = 0.5) -> xr.Dataset:
        """``metrics.compute_metrics`` of every run over the sweep dims, NaN where it did not complete.

        Per folder through ``metrics.cached_metrics``: computed once, kept in the
        folder's metrics.nc, recomputed when a run file changes.
        """
        folders = sorted({p.parent for p in self.paths.values()})
        per_run = xr.concat([metrics.cached_metrics(f, threshold) for f in folders], dim="run", join="outer")
        ids = self.points["run_id"]
        values = per_run.reindex(run=np.unique(ids.values.astype(str))).sel(run=ids).drop_vars("run")
        units = {dim: {h.get(f"param_{dim}_units") for h in self.headers.values()} for dim in self.dims}
        return on_points(values, self.points, {d: u.pop() for d, u in units.items() if len(u) == 1})

    def field_times(self) -> np.ndarray:
        """The field snapshot times of the first completed run (empty if none completed)."""
        done = [rid for rid in self.run_ids() if self.status(rid) == "completed"]
        if not done:
            return np.array([])
        with storage.open_run(self.paths[done[0]]) as ds:
            return ds["time"].values.copy()


# --- reading -----------------------------------------------------------------------------


def run_files(folder: Path) -> list[Path]:
    """The run files of a folder: *.nc without hidden temporaries and the metrics cache."""
    return sorted(p for p in folder.glob("*.nc") if not p.name.startswith(".") and p.name != metrics.CACHE_NAME)


def _header(path: Path) -> dict | None:
    """A run file's attributes, or None if it cannot be read (e.g. not a netCDF file)."""
    try:
        with storage.open_run(path) as ds:
            return dict(ds.attrs)
    except (OSError, ValueError, RuntimeError):
        return None


def _placeholder(template: xr.Dataset) -> xr.Dataset:
    """The template's variables as NaN (-1 for integers), no attributes: a run that did not complete."""
    out = template.copy()
    for name, var in template.data_vars.items():
        out[name] = xr.full_like(var, np.nan if var.dtype.kind == "f" else -1)
    out.attrs = {}
    return out


def _on_points(collection: Collection, read) -> xr.Dataset:
    """``read(path)`` of each completed run, placeholders elsewhere, combined over the sweep dims."""
    points = collection.points
    shape = points["status"].shape
    parts = {}
    for index in itertools.product(*(range(n) for n in shape)):
        rid = str(points["run_id"].values[index])
        if points["status"].values[index] == "completed" and rid in collection.paths:
            parts[index] = read(collection.paths[rid])
    if not parts:
        return xr.Dataset()
    template = next(iter(parts.values()))
    filled = {i: parts[i] if i in parts else _placeholder(template)
              for i in itertools.product(*(range(n) for n in shape))}
    if not shape:
        return filled[()]

    def nested(prefix: tuple):
        if len(prefix) == len(shape):
            return filled[prefix]
        return [nested((*prefix, i)) for i in range(shape[len(prefix)])]

    combined = xr.combine_nested(nested(()), concat_dim=collection.dims, data_vars="all", coords="different",
                                 compat="equals", join="outer", combine_attrs="drop_conflicts")
    return combined.assign_coords({d: points[d] for d in collection.dims})


def _points(dims: list[str], labels: dict[str, list], at: dict[tuple, str], headers: dict[str, dict],
            name: str) -> xr.Dataset:
    """status, failure_reason and run_id over the product of ``labels``; ``at``: label tuple -> run id."""
    shape = tuple(len(labels[d]) for d in dims)
    columns = {k: np.full(shape, "", dtype=object) for k in ("status", "failure_reason", "run_id")}
    for index in itertools.product(*(range(n) for n in shape)):
        rid = at.get(tuple(labels[d][i] for d, i in zip(dims, index)), "")
        attrs = headers.get(rid)
        columns["run_id"][index] = rid
        columns["status"][index] = str(attrs.get("status", "missing")) if attrs else "missing"
        columns["failure_reason"][index] = str(attrs.get("failure_reason", "")) if attrs else ""
    coords = {d: np.asarray(labels[d], dtype=object if any(isinstance(v, str) for v in labels[d]) else None)
              for d in dims}
    return xr.Dataset({k: (dims, v) for k, v in columns.items()}, coords=coords, attrs={"name": name})


def _candidates(attrs: dict) -> dict:
    """The run's values of everything a sweep might vary, from its attributes."""
    coords = {key[len("param_"):]: value for key, value in attrs.items()
              if key.startswith("param_") and not key.endswith("_units")}
    coords.update({dim: attrs[key] for key, dim in _INFERRED.items() if key in attrs})
    return coords


def _inferred(headers: dict[str, dict]) -> xr.Dataset:
    """Dims from what differs between the runs (``run`` if that does not tell every run apart)."""
    values = {rid: _candidates(attrs) for rid, attrs in headers.items()}
    keys = list(dict.fromkeys(k for v in values.values() for k in v))  # the parameters' own order, seed last
    dims = [k for k in keys if len({str(v.get(k)) for v in values.values()}) > 1]
    at = {tuple(v.get(d) for d in dims): rid for rid, v in values.items()}
    if len(at) < len(values) or any(None in key for key in at):
        dims, at = [RUN_DIM], {(rid,): rid for rid in headers}
    labels = {d: sorted({key[i] for key in at}, key=lambda v: (isinstance(v, str), v)) for i, d in enumerate(dims)}
    names = sorted({str(h.get("name", "")) for h in headers.values()})
    return _points(dims, labels, at, headers, " + ".join(names))


def _from_manifest(folder: Path, headers: dict[str, dict]) -> xr.Dataset:
    manifest = storage.read_manifest(folder)
    dims = list(manifest["dims"])
    labels = {axis["name"]: list(axis["labels"]) for axis in manifest["axes"]}
    at = {tuple(labels[d][i] for d, i in zip(dims, run["index"])): run["run_id"] for run in manifest["runs"]}
    return _points(dims, labels, at, headers, manifest["experiment"])


def load_collection(folders) -> Collection:
    """The runs of ``folders`` (one path or several) as a :class:`Collection`.

    Raises FileNotFoundError when a folder is missing or no folder holds a readable run file.
    """
    folders = [Path(folders)] if isinstance(folders, (str, Path)) else [Path(f) for f in folders]
    for folder in folders:
        if not folder.is_dir():
            raise FileNotFoundError(f"{folder}: no such folder")
    paths = {p.stem: p for folder in folders for p in run_files(folder)}
    headers = {rid: h for rid, p in paths.items() if (h := _header(p)) is not None}
    if not headers:
        raise FileNotFoundError(f"no readable run files (*.nc) in {', '.join(map(str, folders))}")
    if len(folders) == 1 and (folders[0] / storage.MANIFEST).is_file():
        points = _from_manifest(folders[0], headers)
    else:
        points = _inferred(headers)
    return Collection(points, {rid: paths[rid] for rid in headers}, headers)
