"""Where does the behaviour change? ``[explore]``: locate the parameter value at which a metric crosses a level.

    [explore]
    metric = "vessel_area"      # a scalar metric (analysis.scalars) or a per-snapshot run variable
    time = 30.0                 # when it is measured (default: time.t_end)
    level = 1.0                 # the transition: the metric crosses this level
    key = "params.mu"           # the axis searched
    bracket = [10.0, 100.0]     # the metric lies on opposite sides of the level at the two ends
    scale = "log"               # bisect in log10(value) (default "linear")
    tol = 0.05                  # stop when the bracket is this narrow (in the scale searched)
    replicates = 2              # seeds per probe (experiment.seed + 0, 1, ...); the metric is their mean
    max_probes = 24             # probes per search at the most

    [[explore.over]]            # optional: one search per value of another setting
    key = "params.M"
    values = [0.0, 1.0]

Bisection on the bracket (robust where replicates make the metric noisy: it
needs only the sign of metric - level). Every probe is a run of an ordinary
points sweep along ``probe``, written by the sweep runner into the results
folder: resumable, locked, cached. The searches are deterministic, so
running again with a smaller ``tol`` (or after a kill) walks the same
midpoints and reuses every probe that exists. The result
(``analysis/explore.nc``) is the threshold of each search with its bracket
and the metric at every probe.

Over 400 lines: the ``[explore]`` section's parsing and checks, the probe
configurations and the bisection over them share the ``Search`` record, and the
result table is the bisection's state written out.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import xarray as xr

from ..config.errors import ConfigError, did_you_mean
from ..config.messages import format_validation_error
from ..config.scenes import merge_overrides, nested
from ..config.schema import RunConfig
from .measurable import measure_problem
from .plan import key_problem, points_sweep

EXPLORE_KEYS = ("metric", "time", "level", "key", "bracket", "scale", "tol", "replicates", "max_probes", "over")
OVER_KEYS = ("key", "values", "labels")
PROBE_DIM = "probe"
TABLE_NAME = "explore.nc"


@dataclass(frozen=True)
class Search:
    """A validated [explore] section and the configuration every probe starts from."""

    metric: str
    time: float
    level: float
    key: str
    bracket: tuple[float, float]
    scale: str
    tol: float
    replicates: int
    max_probes: int
    over_key: str | None
    over_values: tuple
    over_labels: tuple
    base: dict = dataclasses.field(repr=False)
    seed: int = 0

    def to_scale(self, v: float) -> float:
        return math.log10(v) if self.scale == "log" else v

    def from_scale(self, u: float) -> float:
        return 10.0**u if self.scale == "log" else u


def _number(section: dict, name: str, default=None, positive: bool = False) -> tuple[float | None, list[str]]:
    value = section.get(name, default)
    if value is None:
        return None, [f"'explore.{name}' is required but missing"]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None, [f"'explore.{name}': expected a number, got {value!r}"]
    if positive and value <= 0:
        return None, [f"'explore.{name}': expected a number > 0, got {value!r}"]
    return float(value), []


def parse_explore(section, base: dict, seed: int) -> Search:
    """The search of an ``[explore]`` section; ConfigError (without source) listing all problems."""
    if not isinstance(section, dict):
        raise ConfigError([f"'explore' must be a table, got {section!r}"])
    problems = [
        f"unknown key 'explore.{k}'{did_you_mean(k, EXPLORE_KEYS)}; allowed keys here: {', '.join(EXPLORE_KEYS)}"
        for k in section
        if k not in EXPLORE_KEYS
    ]
    metric = section.get("metric")
    if not isinstance(metric, str) or not metric:
        problems.append(f"'explore.metric': expected a metric name such as \"vessel_area\", got {metric!r}")
    t_end = float(base["time"]["t_end"])
    time, p = _number(section, "time", t_end, positive=True)
    problems += p
    if time is not None and time > t_end + 1e-12:
        problems.append(f"'explore.time': expected at most time.t_end = {t_end:g}, got {time:g}")
    level, p = _number(section, "level")
    problems += p
    tol, p = _number(section, "tol", None, positive=True)
    problems += p
    key = section.get("key")
    if key is None:
        problems.append("'explore.key' is required but missing (the setting searched, e.g. \"params.mu\")")
    elif (why := key_problem(key)) is not None:
        problems.append(f"'explore.key': {why}")
    scale = section.get("scale", "linear")
    if scale not in ("linear", "log"):
        problems.append(f'\'explore.scale\': expected "linear" or "log", got {scale!r}')
    bracket = section.get("bracket")
    if not (
        isinstance(bracket, list)
        and len(bracket) == 2
        and all(isinstance(b, (int, float)) and not isinstance(b, bool) and math.isfinite(b) for b in bracket)
        and bracket[0] < bracket[1]
    ):
        problems.append(f"'explore.bracket': expected [low, high] with low < high, got {bracket!r}")
    elif scale == "log" and bracket[0] <= 0:
        problems.append(f"'explore.bracket': a log scale needs low > 0, got {bracket}")
    counts = {}
    for name, default, lo in (("replicates", 1, 1), ("max_probes", 24, 3)):
        value = section.get(name, default)
        if type(value) is not int or value < lo:
            problems.append(f"'explore.{name}': expected an integer >= {lo}, got {value!r}")
        counts[name] = value
    over_key, over_values, over_labels = None, (None,), ("-",)
    over = section.get("over")
    if over is not None:
        if not isinstance(over, list) or len(over) != 1 or not isinstance(over[0], dict):
            problems.append("'explore.over': expected one [[explore.over]] table (key, values)")
        else:
            o = over[0]
            problems += [
                f"unknown key 'explore.over[0].{k}'{did_you_mean(k, OVER_KEYS)}; allowed keys here: "
                f"{', '.join(OVER_KEYS)}"
                for k in o
                if k not in OVER_KEYS
            ]
            over_key = o.get("key")
            if over_key is None or (why := key_problem(over_key)) is not None:
                problems.append(f"'explore.over[0].key': {why if over_key else 'is required but missing'}")
            elif key is not None and (
                over_key == key or over_key.startswith(key + ".") or key.startswith(over_key + ".")
            ):
                problems.append(f"'explore.over[0].key': {over_key!r} conflicts with explore.key {key!r}")
            values = o.get("values")
            if not isinstance(values, list) or not values:
                problems.append(f"'explore.over[0].values': expected a non-empty list, got {values!r}")
            else:
                over_values = tuple(values)
                labels = o.get("labels", values)
                if (
                    not isinstance(labels, list)
                    or len(labels) != len(values)
                    or not all(isinstance(v, (int, float, str)) and not isinstance(v, bool) for v in labels)
                ):
                    problems.append(
                        "'explore.over[0].labels': expected one number or string per value (required "
                        "when the values are tables)"
                    )
                else:
                    over_labels = tuple(labels)
    if problems:
        raise ConfigError(problems)
    return Search(
        metric,
        time,
        level,
        key,
        (float(bracket[0]), float(bracket[1])),
        scale,
        tol,
        counts["replicates"],
        counts["max_probes"],
        over_key,
        over_values,
        over_labels,
        base,
        seed,
    )


def probe_config(search: Search, over_index: int, value: float, replicate: int) -> RunConfig:
    """The run of one probe: the base with the searched value, the other setting, and the replicate's seed."""
    data = merge_overrides(search.base, nested(search.key, float(value)))
    if search.over_key is not None:
        data = merge_overrides(data, nested(search.over_key, search.over_values[over_index]))
    data = {**data, "seed": search.seed + replicate}
    try:
        return RunConfig.model_validate(data)
    except Exception as err:  # noqa: BLE001 - ValidationError, or junk a merge cannot take
        messages = format_validation_error(err) if hasattr(err, "errors") else [f"invalid value: {err}"]
        raise ConfigError(
            [
                f"{m} (probe {search.key} = {value:g}"
                + (f", {search.over_key} = {search.over_labels[over_index]}" if search.over_key else "")
                + ")"
                for m in messages
            ]
        ) from None


def check_probes(search: Search) -> None:
    """Both ends of every search validate and measure the metric at the time (so a bad search fails before
    anything runs: an unknown metric, a time that is not saved)."""
    for i in range(len(search.over_values)):
        for v in search.bracket:
            config = probe_config(search, i, v, 0)
            if problem := measure_problem(search.metric, search.time, config):
                key, why = problem
                where = (
                    f" (probe {search.key} = {v:g}"
                    + (f", {search.over_key} = {search.over_labels[i]}" if search.over_key else "")
                    + ")"
                )
                raise ConfigError([f"'explore.{key}': {why}" + (where if key == "time" else "")])


@dataclass
class _State:
    low: float  # in the searched scale
    high: float
    sign_low: float | None = None
    sign_high: float | None = None
    probes: int = 0
    done: str = ""  # "", "converged", "no crossing", "failed runs", "max probes"


class Explorer:
    """Runs the searches of one experiment, a round of probes at a time, through the sweep runner."""

    def __init__(self, experiment, search: Search, options, run_sweep, values_of):
        self.experiment = experiment
        self.search = search
        self.options = options
        self.run_sweep = run_sweep  # (experiment, options) -> result: the sweep runner
        self.values_of = values_of  # (folder, run_id) -> the metric, or None if the run did not complete
        self.points: list = []
        self.seen: dict[tuple, int] = {}
        self.records: list[dict] = []

    def _point(self, i: int, u: float, rep: int) -> int:
        s = self.search
        value = s.from_scale(u)
        key = (i, round(u, 12), rep)
        if key not in self.seen:
            config = probe_config(s, i, value, rep)
            coords = {"search": str(s.over_labels[i]), "value": value, "replicate": rep}
            label = (
                f"{s.key}={value:.6g}"
                + (f" {s.over_key}={s.over_labels[i]}" if s.over_key else "")
                + f" seed={config.seed}"
            )
            self.seen[key] = len(self.points)
            self.points.append((config, coords, f"probe: {label}", None))
        return self.seen[key]

    def _evaluate(self, wanted: list[tuple[int, float]]) -> dict[tuple[int, float], float | None]:
        """Run every replicate of the wanted (search, value) probes; the mean metric of each (None: a run failed)."""
        s = self.search
        index = {(i, u): [self._point(i, u, r) for r in range(s.replicates)] for i, u in wanted}
        sweep = points_sweep(PROBE_DIM, self.points)
        experiment = dataclasses.replace(self.experiment, sweep=sweep)
        result = self.run_sweep(experiment, self.options)
        folder = result.folder
        out = {}
        for (i, u), ids in index.items():
            vals = [self.values_of(folder, sweep.runs[p].run_id) for p in ids]
            mean = None if any(v is None for v in vals) else float(np.mean(vals))
            out[(i, u)] = mean
            self.records.append(
                {
                    "search": i,
                    "value": s.from_scale(u),
                    "metric": np.nan if mean is None else mean,
                    "spread": float(np.std(vals)) if mean is not None and len(vals) > 1 else 0.0,
                }
            )
        return out

    def run(self) -> xr.Dataset:
        s = self.search
        states = [_State(s.to_scale(s.bracket[0]), s.to_scale(s.bracket[1])) for _ in s.over_values]
        ends = self._evaluate([(i, u) for i, st in enumerate(states) for u in (st.low, st.high)])
        for i, st in enumerate(states):
            a, b = ends[(i, st.low)], ends[(i, st.high)]
            st.probes = 2
            if a is None or b is None:
                st.done = "failed runs"
            elif (a - s.level) * (b - s.level) > 0:
                st.done = "no crossing"
            else:
                st.sign_low, st.sign_high = a - s.level, b - s.level
        while True:
            active = [i for i, st in enumerate(states) if not st.done]
            for i in active:
                st = states[i]
                if st.high - st.low <= s.tol:
                    st.done = "converged"
                elif st.probes >= s.max_probes:
                    st.done = "max probes"
            active = [i for i in active if not states[i].done]
            if not active:
                break
            mids = {i: 0.5 * (states[i].low + states[i].high) for i in active}
            got = self._evaluate([(i, u) for i, u in mids.items()])
            for i, u in mids.items():
                st = states[i]
                st.probes += 1
                value = got[(i, u)]
                if value is None:
                    st.done = "failed runs"
                elif (value - s.level) * st.sign_low > 0:
                    st.low, st.sign_low = u, value - s.level
                else:
                    st.high, st.sign_high = u, value - s.level
        return self._table(states)

    def _table(self, states) -> xr.Dataset:
        import xarray as xr  # here, not at the top: loading an experiment file (validate) imports this module

        # deferred, start-up: loads xarray (importing this module alone does not)
        from .folder import coordinate_attrs

        s = self.search
        found = [st.done == "converged" for st in states]
        mid = [s.from_scale(0.5 * (st.low + st.high)) if ok else np.nan for st, ok in zip(states, found)]
        key = coordinate_attrs(s.key.rsplit(".", 1)[-1], (s.key,))  # the searched key's long_name and unit
        unit = key.get("model_units", "")
        metric = f"{s.metric} at t = {s.time:g}"

        def of_key(text: str) -> dict:
            # deferred, start-up: loads numba, xarray and scipy (importing this module alone does not)
            # deferred, start-up: loads numba, xarray and scipy (importing this module alone does not)
            from ..simulation.dataset import with_unit

            return {"long_name": with_unit(text, unit), **({"model_units": unit} if unit else {})}

        over = s.over_key or ""
        over_name = over.rsplit(".", 1)[-1] if over else ""
        ds = xr.Dataset(
            {
                "threshold": ("search", np.asarray(mid, float), of_key(f"{s.key} where {metric} crosses {s.level:g}")),
                "low": (
                    "search",
                    np.asarray([s.from_scale(st.low) for st in states]),
                    of_key(f"{s.key} at the bracket's low end (the metric on the side of the search's low end)"),
                ),
                "high": (
                    "search",
                    np.asarray([s.from_scale(st.high) for st in states]),
                    of_key(f"{s.key} at the bracket's high end"),
                ),
                "probes": ("search", np.asarray([st.probes for st in states]), {"long_name": "probes run"}),
                "outcome": (
                    "search",
                    np.asarray([st.done for st in states], dtype=object),
                    {"long_name": "how the search ended (converged, no crossing, failed runs, max probes)"},
                ),
                "probe_search": (
                    "probe",
                    np.asarray([r["search"] for r in self.records]),
                    {"long_name": "the search of each probe (index along search)"},
                ),
                "probe_value": (
                    "probe",
                    np.asarray([r["value"] for r in self.records], float),
                    of_key(f"{s.key} of each probe"),
                ),
                "probe_metric": (
                    "probe",
                    np.asarray([r["metric"] for r in self.records], float),
                    {"long_name": f"mean {metric} over {s.replicates} replicate(s)"},
                ),
                "probe_spread": (
                    "probe",
                    np.asarray([r["spread"] for r in self.records], float),
                    {"long_name": f"standard deviation of {metric} over the replicates"},
                ),
            },
            coords={
                "search": (
                    "search",
                    np.asarray([str(v) for v in s.over_labels], dtype=object),
                    {"long_name": f"search: the label of {over} it holds" if over else "search"},
                )
            },
        )
        if over and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in s.over_values):
            ds = ds.assign_coords(
                {over_name: ("search", np.asarray(s.over_values, float), coordinate_attrs(over_name, (over,)))}
            )
        ds.attrs.update(
            {
                "metric": s.metric,
                "time": s.time,
                "level": s.level,
                "key": s.key,
                "scale": s.scale,
                "tol": s.tol,
                "replicates": s.replicates,
                "over_key": s.over_key or "",
                "experiment": self.experiment.name,
            }
        )
        return ds


def explore(experiment, options, run_sweep, values_of) -> tuple[xr.Dataset, Path]:
    """Run the experiment's searches; (table, path of analysis/explore.nc)."""
    from .derived import stamp
    from .folder import analysis_path  # start-up: these import xarray, which loading a file does not need

    # deferred, start-up: loads xarray (importing this module alone does not)
    from .runfile import write_run

    table = Explorer(experiment, experiment.explore, options, run_sweep, values_of).run()
    folder = experiment.output_dir(options.out_dir)
    return table, write_run(stamp(table, folder), analysis_path(folder, TABLE_NAME))
