"""The sections of a report, each (ident, title, HTML body) from what the folder's readers return.

Nothing here measures or draws: the run states are ``sweep.status.sweep_states``
(what ``angio-sweep status`` reports), the metrics ``plotting.PlotJob.metric_values``
(``analysis.metrics``, cached in the folder), the figures ``plotting``, the
sensitivity, explore and study tables those that their commands wrote.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import xarray as xr

from ..analysis import sensitivity
from ..plotting.job import DEFAULT_METRICS, NotApplicable
from ..sweep import derived, explore
from ..sweep.folder import analysis_path
from ..sweep.folder_errors import CorruptFileError
from ..sweep.status import state_reason
from . import html
from .figures import Figures

Section = tuple[str, str, str]
STATES = ("completed", "failed", "running", "missing", "corrupt")
MAX_ROWS = 500  # rows of a study's table shown; the whole table is in the folder's analysis/


def _label(value) -> str:
    return html.number(value) if isinstance(value, (int, float, np.integer, np.floating)) else str(value)


def _point_values(manifest: dict, run: dict) -> list:
    """A points design's per-point values (a Morris sample's parameters, a study's method and dt...)."""
    return [values[run["index"][0]] for values in (manifest.get("coordinates") or {}).values()]


def overview(folder: Path, manifest: dict, states: dict[str, dict]) -> Section:
    """The experiment, the counts of each state, the axes (name, keys, labels) and a design's settings."""
    counts = {s: sum(st["state"] == s for st in states.values()) for s in STATES}
    n = len(manifest["runs"])
    body = html.paragraph(
        f"Experiment {manifest['experiment']}: {n} run{'s' * (n != 1)} over "
        + (" x ".join(f"{d} {k}" for d, k in zip(manifest["dims"], manifest["shape"])) or "no axes")
        + "; "
        + ", ".join(f"{counts[s]} {s}" for s in STATES if counts[s] or s in ("completed", "failed"))
        + "."
    )
    rows = [
        [axis["name"], ", ".join(axis["keys"]) or "(the design's points)", len(axis["labels"])]
        + [", ".join(_label(v) for v in axis["labels"])]
        for axis in manifest["axes"]
    ]
    body += html.table(("axis", "sets", "labels", "values"), rows, ident="axes")
    coordinates = manifest.get("coordinates") or {}
    if coordinates:
        body += html.paragraph(
            f"Values per point of the design (columns of the run table): {', '.join(coordinates)}.", note=True
        )
    design = manifest.get("design")
    if design:
        settings = [(k, v) for k, v in design.items() if k not in ("ranges", "problem", "rows")]
        body += html.key_values(settings)
        body += html.table(
            ("range", "bounds", "scale"),
            ([r["key"], " .. ".join(map(_label, r.get("bounds", []))), r.get("scale", "")] for r in design["ranges"]),
        )
    return "sweep", "Sweep", body


def runs(manifest: dict, states: dict[str, dict]) -> Section:
    """Every run: its labels, state, wall time and, for a failure, the step and reason (a table row each)."""
    coordinates = list(manifest.get("coordinates") or {})
    head = ["run id", *manifest["dims"], *coordinates, "state", "wall time [s]", "failed at step", "reason"]
    rows, classes = [], []
    for run in manifest["runs"]:
        state = states[run["run_id"]]
        step = state.get("failure_step") if state["state"] == "failed" else None
        rows.append(
            [
                run["run_id"],
                *(_label(run["coords"][d]) for d in manifest["dims"]),
                *_point_values(manifest, run),
                state["state"],
                float(state.get("wall_time", np.nan)),
                "" if step is None else step,
                state_reason(state),
            ]
        )
        classes.append(state["state"])
    return "runs", "Runs", html.table(head, rows, classes, ident="run-table")


def figures(drawn: Figures) -> Section:
    """The figures, grouped by kind (the part of the file name before its first '_': snapshots, facets...)."""
    groups: dict[str, list[str]] = {}
    for caption, uri in drawn.images:
        groups.setdefault(caption.split("_")[0], []).append(html.figure(uri, caption))
    body = "".join(html.heading(kind) + "".join(shown) for kind, shown in groups.items())
    if not drawn.images:
        body += html.paragraph("No figure: the folder supports none of the figure kinds.", note=True)
    if drawn.warnings or drawn.skipped:
        body += html.paragraph("Not drawn, and notes:", note=True) + html.notes([*drawn.warnings, *drawn.skipped])
    return "figures", "Figures", body


def _last(da: xr.DataArray) -> tuple[xr.DataArray, float | None]:
    """A metric at its last saved time (vessel metrics: ``time``, the cells': ``cell_time``)."""
    tdim = next((d for d in ("time", "cell_time") if d in da.dims), None)
    if tdim is None:
        return da, None
    return da.isel({tdim: -1}), float(da[tdim].values[-1])


def metrics(manifest: dict, job) -> Section:
    """Each run's metrics (``DEFAULT_METRICS``) at the last saved time; '-' where a run did not complete."""
    try:
        values = job.metric_values
    except NotApplicable as why:
        return "metrics", "Metrics", html.paragraph(f"No metrics: {why}.", note=True)
    dims = manifest["dims"]
    columns = []
    for name in DEFAULT_METRICS:
        if name not in values:
            continue
        last, t = _last(values[name])
        if set(last.dims) - set(dims):
            continue  # a metric with more dims than the sweep's (none of the defaults)
        unit = last.attrs.get("units", "")
        columns.append((f"{name}{f' [{unit}]' if unit and unit != '1' else ''} at t = {_label(t)}", last))
    head = ["run id", *dims, *(c for c, _ in columns)]
    rows = []
    for run in manifest["runs"]:
        where = dict(zip(dims, run["index"]))
        rows.append(
            [
                run["run_id"],
                *(_label(run["coords"][d]) for d in dims),
                *(float(da.isel(where).values) for _, da in columns),
            ]
        )
    body = html.paragraph(
        "Each run's metrics at the last saved time (computed by analysis.metrics from the run files, cached in "
        "the folder's analysis/metrics.nc); '-' where a run did not complete.",
        note=True,
    )
    return "metrics", "Metrics", body + html.table(head, rows, ident="metric-table")


def _read_table(folder: Path, name: str) -> xr.Dataset | str | None:
    """The table, checked as ``plot`` checks it (digest, fill values, staleness); the problem's text if it
    fails a check (the page says so instead of showing what the runs no longer say); None if absent."""
    path = analysis_path(folder, name)
    if not path.is_file():
        return None
    try:
        table = derived.read_table(path)
    except CorruptFileError as err:
        return str(err)
    if problem := derived.stale_problem(table, folder):
        return f"{path}: {problem}"
    return table


def sensitivity_section(folder: Path) -> Section | None:
    """The indices of ``angio-sweep sensitivity`` (analysis/sensitivity.nc): per metric and time, ranked."""
    table = _read_table(folder, sensitivity.TABLE_NAME)
    if table is None:
        return None
    if isinstance(table, str):
        return "sensitivity", "Sensitivity", html.paragraph(f"Not shown: {table}.")
    table = sensitivity.upgrade(table)
    morris = table.attrs.get("design") == "morris"
    names = ("mu_star", "mu_star_conf", "sigma") if morris else ("S1", "S1_conf", "ST", "ST_conf")
    rank = "mu_star" if morris else "ST"
    rows = []
    for metric in table["metric"].values.tolist():
        for t in table["time"].values.tolist():
            sel = table.sel(metric=metric, time=t)
            order = np.argsort(-np.nan_to_num(sel[rank].values, nan=-np.inf))
            for i in order:
                rows.append(
                    [metric, float(t), str(sel["parameter"].values[i]), *(float(sel[n].values[i]) for n in names)]
                )
    a = table.attrs
    body = html.paragraph(
        f"{a.get('design')} design, {table.sizes.get('sample', 0)} samples; intervals at "
        f"{100 * float(a.get('conf_level', 0.95)):g} % from {a.get('num_resamples')} bootstrap resamples; "
        f"parameters ranked by {rank} (the folder's analysis/sensitivity.nc)."
    )
    body += html.table(("metric", "t", "parameter", *names), rows, ident="indices")
    return "sensitivity", "Sensitivity", body


def explore_section(folder: Path) -> Section | None:
    """The searches of an [explore] section (analysis/explore.nc): each threshold, and every probe."""
    table = _read_table(folder, explore.TABLE_NAME)
    if table is None:
        return None
    if isinstance(table, str):
        return "explore", "Explore", html.paragraph(f"Not shown: {table}.")
    a = table.attrs
    body = html.paragraph(
        f"Where {a.get('metric')} at t = {_label(a.get('time'))} crosses {_label(a.get('level'))}: bisection in "
        f"{a.get('key')} ({a.get('scale')} scale) to {_label(a.get('tol'))}, {a.get('replicates')} seed(s) per probe"
        + (f", one search per value of {a['over_key']}" if a.get("over_key") else "")
        + "."
    )
    searches = ("outcome", "threshold", "low", "high", "probes")
    body += html.table(
        ("search", *searches),
        (
            [str(label), *(_value(table[v].values[i]) for v in searches)]
            for i, label in enumerate(table["search"].values.tolist())
        ),
        ident="explore-searches",
    )
    labels = table["search"].values.tolist()
    body += html.table(
        ("search", a.get("key", "value"), f"{a.get('metric')} (mean)", "spread (sd)"),
        (
            [str(labels[int(s)]), float(v), float(m), float(sd)]
            for s, v, m, sd in zip(
                *(table[n].values for n in ("probe_search", "probe_value", "probe_metric", "probe_spread"))
            )
        ),
        ident="explore-probes",
    )
    return "explore", "Explore", body


def _value(value):
    return value.item() if isinstance(value, np.generic) else value


def study_section(study, table: xr.Dataset) -> Section:
    """A study's table (work-precision or stability), as its command wrote it to analysis/."""
    body = html.paragraph(f"{study.kind} study: its table, from the folder's analysis/ (or built from its runs now).")
    for dims, names in _by_dims(table):
        frame = table[names].to_dataframe().reset_index() if dims else None
        if frame is None:
            body += html.key_values((n, _value(table[n].values.item())) for n in names)
            continue
        shown = frame.head(MAX_ROWS)
        if len(frame) > len(shown):
            body += html.paragraph(f"The first {len(shown)} of {len(frame)} rows.", note=True)
        body += html.table(
            [str(c) for c in shown.columns],
            ([_value(v) for v in row] for row in shown.itertuples(index=False)),
            ident=f"study-{'-'.join(dims)}",
        )
    return "study", "Study", body


def _by_dims(table: xr.Dataset) -> Iterable[tuple[tuple[str, ...], list[str]]]:
    groups: dict[tuple[str, ...], list[str]] = {}
    for name, var in table.data_vars.items():
        groups.setdefault(tuple(map(str, var.dims)), []).append(str(name))
    return groups.items()


# --- provenance ---------------------------------------------------------------------------

PROVENANCE = ("angio_sweep_version", "git_commit", "git_dirty", "source", "host", "experiment_name")
PROVENANCE_TOO = ("experiment_file_path", "experiment_file_sha256", "overrides", "model", "Conventions")
# per run by nature (or long): not compared across runs
PER_RUN = {
    "run_id", "status", "failure_reason", "failure_step", "failure_time", "started", "wall_time", "cpu_time",
    "steps_taken", "solver_time", "tracker_time", "compile_time", "setup_time", "compute_time",
    "compute_cpu_time", "solver_info", "title", "history", "config_json", "experiment_file_text",
}  # fmt: skip


def provenance(manifest: dict, headers: dict[str, dict]) -> Section:
    """Where the results came from: the manifest, the attributes every run file shares, what differs, the file."""
    body = html.key_values(
        [
            ("experiment", manifest["experiment"]),
            ("experiment file (when run)", manifest.get("experiment_file", "")),
            ("written by angio-sweep", manifest.get("angio_sweep_version", "")),
            ("manifest format", manifest.get("format", "")),
            ("run files read", len(headers)),
        ],
        ident="manifest",
    )
    shared, differ = _compare(headers)
    started = sorted(str(h["started"]) for h in headers.values() if "started" in h)
    first = [k for k in (*PROVENANCE, *sorted(k for k in shared if k.endswith("_version")), *PROVENANCE_TOO)]
    rows = [(k, shared[k]) for k in dict.fromkeys(first) if k in shared]
    rows += [(k, f"differs between runs: {', '.join(map(str, values[:4]))}{' ...' if len(values) > 4 else ''}")
             for k, values in differ.items() if k in first]  # fmt: skip
    if started:
        rows.append(("runs started", f"{started[0]} .. {started[-1]}"))
    body += html.paragraph("Recorded in every run file (attributes):") + html.key_values(rows, ident="run-attributes")
    rest = [(k, v) for k, v in shared.items() if k not in first]
    if rest:
        body += html.details(
            f"The configuration every run shares ({len(rest)} attributes)", html.key_values(rest, ident="shared")
        )
    varying = [k for k in differ if k not in first]
    if varying:
        body += html.paragraph(f"Attributes that differ between runs (the swept keys): {', '.join(varying)}.")
    if manifest.get("experiment_text"):
        body += html.details("The experiment file, as run", html.preformatted(manifest["experiment_text"]))
    return "provenance", "Provenance", body


def _compare(headers: dict[str, dict]) -> tuple[dict, dict[str, list]]:
    """(attributes with one value in every run file, {attribute: its distinct values} for the others)."""
    shared, differ = {}, {}
    keys = dict.fromkeys(k for h in headers.values() for k in h)
    for key in keys:
        if key in PER_RUN or key.startswith("sweep_"):
            continue
        values = list(dict.fromkeys(_label(_value(h[key])) if key in h else "(absent)" for h in headers.values()))
        if len(values) == 1:
            shared[key] = values[0]
        else:
            differ[key] = values
    return shared, differ
