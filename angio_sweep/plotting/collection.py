"""The runs of a result folder, placed on the sweep's dims: status, files, combined data, metrics.

The dims come from the folder's sweep manifest (``sweep.json``, written by
``angio-sweep run``) through ``sweep_points``, the reader every part of
the package uses: the experiment's axes and labels, in its order, and for each
dim the configuration keys its axis sets (``key_dim("params.mu")`` finds the mu
axis whatever it is named). Nothing is guessed: a folder without a manifest
(run files written by hand) lists its runs along one dim, ``run``, labelled by
run id (no dim at all for a lone run).

Files are read eagerly and closed at once, never held open: reopening a file
with variable-length strings while xarray holds another handle on it crashes
HDF5 (pydata/xarray#8289). ``runfile`` now writes fixed-width strings, but
result files written before that still have them, and a plot of an old folder
must not take the process down. A figure asks :meth:`Collection.combined` for
the time it shows, so memory holds only what is drawn. (``api.open_sweep``'s
lazy dataset works with the figure functions too, for files that are safe.)
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from ..analysis import metrics
from ..analysis.selection import resolve
from ..sweep import runfile
from ..sweep.folder import MANIFEST, axis_keys, read_manifest, sweep_points
from .metric_plots import on_points

RUN_DIM = "run"


@dataclass(frozen=True)
class Collection:
    """Where every run of a sweep is and how it ended; its data on demand.

    ``points`` holds ``status`` ("completed", "failed", "missing"),
    ``failure_reason`` and ``run_id`` over the sweep dims (coordinates: the labels).
    """

    points: xr.Dataset
    paths: dict[str, Path]
    headers: dict[str, dict]
    keys: dict[str, tuple[str, ...]] = field(default_factory=dict)  # dim -> the configuration keys its axis sets

    @property
    def dims(self) -> list[str]:
        return list(self.points["status"].dims)

    def key_dim(self, key: str) -> str | None:
        """The dim whose axis sets configuration key ``key`` (e.g. ``params.mu``), or None."""
        return next((dim for dim, keys in self.keys.items() if key in keys), None)

    @property
    def name(self) -> str:
        return str(self.points.attrs.get("name", "sweep"))

    def select(self, selections) -> Collection:
        """The runs at one label of each selected dim (``[("mu", "10"), ...]``, as ``--sel`` gives them): those
        dims dropped, as ``Dataset.sel`` drops them; ValueError naming a bad --sel (``analysis.selection``)."""
        if not selections:
            return self
        coords = {dim: self.points[dim].values for dim in self.dims}
        chosen = resolve(selections, coords, self.keys)
        keys = {dim: k for dim, k in self.keys.items() if dim not in chosen}
        where = ", ".join(f"{d} = {v:g}" if isinstance(v, float) else f"{d} = {v}" for d, v in chosen.items())
        points = self.points.sel(chosen).assign_attrs(name=f"{self.name} ({where})")  # titles say what was chosen
        return dataclasses.replace(self, points=points, keys=keys)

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
        return runfile.read_run(self.paths[run_id]).assign_coords(self.coords_of(run_id))

    def combined(self, time: float | None = None) -> xr.Dataset:
        """f, position and c of the completed runs over the sweep dims, plus ``points``.

        ``time``: only the field snapshot at that time (runs without one get NaN);
        runs that did not complete are NaN throughout. Attributes: those all runs share.
        """

        def part(path: Path) -> xr.Dataset:
            with runfile.open_run(path) as ds:
                subset = ds[["f", "position", "c"]]
                if time is not None:
                    subset = subset.reindex(time=[time], method="nearest", tolerance=1e-6 * max(1.0, abs(time)))
                return runfile.loaded(subset, path)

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

    def failure_times(self) -> xr.DataArray:
        """``failure_time`` of each run over the sweep dims (its attribute; NaN for completed and missing runs)."""
        ids = self.points["run_id"]
        values = [float(self.headers.get(str(rid), {}).get("failure_time", np.nan)) for rid in ids.values.ravel()]
        return xr.DataArray(
            np.asarray(values).reshape(ids.shape), dims=ids.dims, coords=ids.coords, name="failure_time"
        )

    def field_times(self, completed_only: bool = True) -> np.ndarray:
        """The field snapshot times of the first completed run (empty if none completed); with
        ``completed_only=False``, of the first run file when none completed (a failed run's snapshots)."""
        done = [rid for rid in self.run_ids() if self.status(rid) == "completed"]
        if not done and not completed_only:
            done = self.run_ids()
        if not done:
            return np.array([])
        with runfile.open_run(self.paths[done[0]]) as ds:
            return runfile.loaded(ds["time"], self.paths[done[0]]).values.copy()


# --- reading -----------------------------------------------------------------------------


def run_files(folder: Path) -> list[Path]:
    """The run files of a folder: *.nc without hidden temporaries (derived tables live in analysis/)."""
    return sorted(p for p in folder.glob(f"*{runfile.RUN_SUFFIX}") if not p.name.startswith("."))


def _header(path: Path) -> dict | None:
    """A run file's attributes, or None if it cannot be read (e.g. not a netCDF file)."""
    try:
        with runfile.open_run(path) as ds:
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
    if not parts:  # no completed run: the grid and times of any run file, so empty panels keep their axes
        ids = [str(r) for r in points["run_id"].values.ravel() if str(r) in collection.paths]
        if not ids:
            return xr.Dataset()
        template = _placeholder(read(collection.paths[ids[0]]))
    else:
        template = next(iter(parts.values()))
    filled = {
        i: parts[i] if i in parts else _placeholder(template) for i in itertools.product(*(range(n) for n in shape))
    }
    if not shape:
        return filled[()]

    def nested(prefix: tuple):
        if len(prefix) == len(shape):
            return filled[prefix]
        return [nested((*prefix, i)) for i in range(shape[len(prefix)])]

    combined = xr.combine_nested(
        nested(()),
        concat_dim=collection.dims,
        data_vars="all",
        coords="different",
        compat="equals",
        join="outer",
        combine_attrs="drop_conflicts",
    )
    return combined.assign_coords({d: points[d] for d in collection.dims})


def _listed(headers: dict[str, dict]) -> tuple[xr.Dataset, dict]:
    """A folder without a manifest: its runs along ``run`` (no dims for a lone run); no axis keys."""
    ids = sorted(headers)
    dims = [RUN_DIM] if len(ids) > 1 else []
    shape = (len(ids),) if dims else ()
    columns = {"status": [], "failure_reason": [], "run_id": []}
    for rid in ids:
        columns["run_id"].append(rid)
        columns["status"].append(str(headers[rid].get("status", "missing")))
        columns["failure_reason"].append(str(headers[rid].get("failure_reason", "")))
    data = {k: (dims, np.asarray(v, dtype=object).reshape(shape)) for k, v in columns.items()}
    coords = {RUN_DIM: np.asarray(ids, dtype=object)} if dims else {}
    names = " + ".join(sorted({str(h.get("name", "")) for h in headers.values()}))
    return xr.Dataset(data, coords=coords, attrs={"name": names}), {}


def _from_manifest(folder: Path) -> tuple[xr.Dataset, dict]:
    manifest = read_manifest(folder)
    points = sweep_points(folder, manifest)
    points.attrs["name"] = manifest["experiment"]
    return points, axis_keys(manifest)


def load_collection(folder) -> Collection:
    """The runs of a results folder as a :class:`Collection`.

    Raises FileNotFoundError when the folder is missing or holds no readable run file.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such folder")
    paths = {p.stem: p for p in run_files(folder)}
    headers = {rid: h for rid, p in paths.items() if (h := _header(p)) is not None}
    if not headers:
        raise FileNotFoundError(f"no readable run files (*.nc) in {folder}")
    points, keys = _from_manifest(folder) if (folder / MANIFEST).is_file() else _listed(headers)
    return Collection(points, {rid: paths[rid] for rid in headers if rid in paths}, headers, keys)
