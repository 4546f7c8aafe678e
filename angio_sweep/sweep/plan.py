"""Sweeps: the ``[sweep]`` section of an experiment file, expanded into fully resolved runs.

Axes are declared, never guessed from the shape of a value (a VEGF centre
``[50.0, 0.0]`` is one value). Each axis becomes one dimension of the combined
dataset, named by ``name`` and labelled by ``labels``::

    [sweep]
    replicates = 3                 # axis "seed": experiment.seed + 0, 1, 2
    # seeds = [0, 7, 11]           # ... or explicit seeds (not both)

    [[sweep.axes]]                 # a product axis: one key, one value per point
    name = "mu"                    # dimension name (letters, digits, '_')
    key = "params.mu"              # the configuration key it sets
    values = [1.0, 10.0, 100.0]    # labels default to the values for numbers and strings

    [[sweep.axes]]
    name = "vegf"
    key = "vegf"                   # a whole section: a table per value
    values = [{kind = "none"}, {kind = "linear", slope = [100.0, 0.0]},
              {kind = "gaussian", amplitude = 1000.0, rate = 0.001, centre = [50.0, 0.0]}]
    labels = ["none", "linear", "tumour"]   # required when values are tables or lists

    [[sweep.axes]]                 # a zipped axis: several keys vary together
    name = "grid"
    keys = ["grid.shape", "time.dt"]
    values = [[[128, 128], 0.002], [[256, 256], 0.001]]   # one list (a value per key) per point
    labels = ["128", "256"]

The runs are the product of all axes in file order, the seed axis last. Each
run starts from the scene's defaults with the file's sections merged in; then
every axis merges its value at its key (a VEGF or stepper table of another
``kind``/``name`` replaces the section, one of the same kind merges into it,
as in the sections themselves). Every expanded run is validated; all problems
are reported at once, with the runs they occur in. Two axes may not set the
same key (or one a part of the other), and two points may not resolve to the
same configuration.

Runs that differ only in deterministic settings share the initial cells and
the noise, because both random streams derive from the seed alone
(``scenes.rng_streams``): pairs like M = 0 / M = 1 are paired comparisons.

Over 400 lines: parsing a ``[sweep]`` section and expanding it are one contract (every message names a key the parser read); what is long is the per-key error messages.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from .._version import __version__
from ..config.errors import ConfigError, did_you_mean
from ..config.messages import format_validation_error, model_members
from ..config.scenes import merge_overrides, nested
from ..config.schema import SEED_LIMIT, RunConfig

SWEEP_KEYS = ("axes", "replicates", "seeds")
AXIS_KEYS = ("name", "key", "keys", "values", "labels")
SEED_DIM = "seed"
# dimension and variable names of a run's dataset and of the combined one: an axis may not take them
RESERVED_NAMES = frozenset(
    {
        "time",
        "x",
        "y",
        "z",
        "cell_time",
        "cell",
        "axis",
        "f",
        "H",
        "c",
        "mass",
        "energy",
        "f_min",
        "f_max",
        "h_max",
        "n_support",
        "step",
        "position",
        "polarity",
        "velocity",
        "status",
        "failure_reason",
        "failure_step",
        "run_id",
        "wall_time",
        SEED_DIM,
    }
)
UNSWEEPABLE = {
    "name": "the experiment name is fixed by [experiment] name",
    "scene": "a scene sets many defaults; use one experiment file per scene",
    "seed": "use sweep.replicates or sweep.seeds for the seed axis",
}
MAX_RUNS = 100_000
ZIP_HINT = (
    "; zipped axes are [[sweep.axes]] with keys = [...] (several keys varying together, "
    "one list of values per point), not [[sweep.zip]]"
)
_DIM_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


@dataclass(frozen=True)
class Axis:
    """One dimension of a sweep: the keys it sets, one value per point (a tuple per point if zipped)."""

    name: str
    keys: tuple[str, ...]
    values: tuple
    labels: tuple

    @property
    def zipped(self) -> bool:
        return len(self.keys) > 1

    def settings(self, i: int) -> list[tuple[str, Any]]:
        """(key, value) pairs that point ``i`` of this axis sets."""
        if self.zipped:
            return list(zip(self.keys, self.values[i]))
        return [(self.keys[0], self.values[i])]

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "keys": list(self.keys),
            "labels": list(self.labels),
            "values": [list(v) if self.zipped else v for v in self.values],
        }


@dataclass(frozen=True)
class PlannedRun:
    """A point of the sweep: its position (index per axis), labels, configuration and id.

    ``budget``: seconds of compute after which the run is stopped and recorded as
    failed (studies set one; None: no limit). It is how a run is executed, not
    what it computes, so it is not part of the run id. ``description``: a label
    for points whose coordinates say little by themselves (a study's point number).
    """

    index: tuple[int, ...]
    coords: dict[str, Any]
    config: RunConfig
    run_id: str
    budget: float | None = None
    description: str = ""

    @property
    def label(self) -> str:
        """``mu=10 M=1 vegf=tumour seed=0`` (empty for a file without a sweep)."""
        if self.description:
            return self.description
        return " ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in self.coords.items())


@dataclass(frozen=True)
class Sweep:
    """The axes of a sweep and its runs in product order (the last axis fastest).

    A *grid* design is the product of its axes. A *points* design (a study's
    runs, a sampling design) has one axis whose labels number the points, and
    ``coordinates`` give each point's values along it (method, dt, grid, ...);
    several points may share one configuration, and so one run file.
    """

    axes: tuple[Axis, ...]
    runs: tuple[PlannedRun, ...]
    coordinates: dict[str, tuple] = field(default_factory=dict)
    design: dict | None = None  # a sampling design's record (sweep.designs), kept in the manifest

    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.labels) for a in self.axes)

    @property
    def unique_runs(self) -> tuple[PlannedRun, ...]:
        """One planned run per run id (the first point of each), in plan order: what the runner computes."""
        first: dict[str, PlannedRun] = {}
        for run in self.runs:
            first.setdefault(run.run_id, run)
        return tuple(first.values())

    def axes_json(self) -> list[dict]:
        return [a.to_json() for a in self.axes]


def points_sweep(dim: str, points: Sequence[tuple[RunConfig, dict[str, Any], str, float | None]]) -> Sweep:
    """A points design: ``(config, coordinates, description, budget)`` per point, along dimension ``dim``."""
    labels = tuple(range(len(points)))
    axis = Axis(dim, (), labels, labels)
    names = list(dict.fromkeys(k for _, coords, _, _ in points for k in coords))
    coordinates = {name: tuple(coords.get(name) for _, coords, _, _ in points) for name in names}
    runs = tuple(
        PlannedRun((i,), {dim: i}, config, run_id(config), budget, description)
        for i, (config, _, description, budget) in enumerate(points)
    )
    return Sweep((axis,), runs, coordinates)


# --- identity ------------------------------------------------------------------------


def run_id(config: RunConfig) -> str:
    """16 hex chars of sha256(package version + canonical config JSON).

    The version is part of the identity because a new release may change the
    numerics: its results must not be mistaken for (and skipped as) old ones.
    """
    digest = hashlib.sha256(f"angio-sweep {__version__}\n{config.to_json()}".encode())
    return digest.hexdigest()[:16]


# --- parsing -------------------------------------------------------------------------


def _short(value, limit: int = 200) -> str:
    """``repr(value)``, cut to ``limit`` characters (a message never quotes a whole huge list)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 4] + " ..."


def _canonical(value) -> str:
    """A value's identity for duplicate checks (TOML values are JSON-like; dates fall back to str)."""
    return json.dumps(value, sort_keys=True, default=str)


def key_problem(key) -> str | None:
    """Why ``key`` names no configuration setting, or None.

    Walks the RunConfig schema: every part must be a field of the section it is
    in (for a VEGF profile or stepper, a field of at least one kind).
    """
    if not isinstance(key, str) or not key:
        return f"expected a key path such as 'params.mu', got {key!r}"
    parts = key.split(".")
    if parts[0] in UNSWEEPABLE:
        return f"'{parts[0]}' cannot be swept: {UNSWEEPABLE[parts[0]]}"
    models: list = [RunConfig]
    for depth, part in enumerate(parts):
        fields: dict = {}
        for model in models:
            fields.update(model.model_fields)
        if part not in fields:
            where = ".".join(parts[:depth]) or "the top level"
            allowed = sorted(k for k in fields if depth or k not in UNSWEEPABLE)
            return (
                f"{key!r} names no setting: no {part!r} in {where}{did_you_mean(part, allowed)}; "
                f"expected one of: {', '.join(allowed)}"
            )
        models = [m for m in (model_members(fields[part].annotation)) if m is not RunConfig]
        if not models and depth < len(parts) - 1:
            return f"{key!r} names no setting: {'.'.join(parts[: depth + 1])!r} is a value, not a section"
    return None


def _default_labels(keys: tuple[str, ...], values: list, where: str) -> tuple[list | None, list[str]]:
    """Labels for values that label themselves: numbers and strings, or tables with distinct kinds/names."""
    if len(keys) == 1 and all(isinstance(v, (int, float, str)) and not isinstance(v, bool) for v in values):
        return list(values), []
    if len(keys) == 1 and all(isinstance(v, dict) for v in values):
        for tag in ("kind", "name"):
            tags = [v.get(tag) for v in values]
            if all(isinstance(t, str) for t in tags) and len(set(tags)) == len(tags):
                return tags, []
    return None, [
        f"'{where}.labels' is required: the values are tables or lists; "
        f'expected one short label per value (e.g. labels = ["a", "b"])'
    ]


def _label_problems(labels, n: int, where: str) -> list[str]:
    if not isinstance(labels, list):
        return [f"'{where}.labels': expected a list of labels, got {labels!r}"]
    if len(labels) != n:
        return [f"'{where}.labels': expected {n} labels (one per value), got {len(labels)}"]
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in labels)
    strings = all(isinstance(v, str) and v for v in labels)
    if not (numbers or strings):
        return [f"'{where}.labels': expected all numbers or all non-empty strings, got {labels!r}"]
    if numbers and any(v != v for v in labels):
        return [f"'{where}.labels': expected numbers that are not nan, got {labels!r}"]
    if len({_canonical(v) for v in labels}) != len(labels):
        return [f"'{where}.labels': expected distinct labels, got {labels!r}"]
    return []


def _axis_keys(axis: dict, where: str) -> tuple[tuple[str, ...], list[str]]:
    if ("key" in axis) == ("keys" in axis):
        return (), [f"'{where}': expected exactly one of 'key' (one setting) or 'keys' (settings zipped together)"]
    if "key" in axis:
        keys = [axis["key"]]
        names = [f"{where}.key"]
    else:
        keys = axis["keys"]
        if not isinstance(keys, list) or len(keys) < 2:
            return (), [f"'{where}.keys': expected a list of at least 2 key paths, got {keys!r}"]
        names = [f"{where}.keys[{i}]" for i in range(len(keys))]
    problems = [f"'{n}': {p}" for n, k in zip(names, keys) if (p := key_problem(k))]
    if not problems and len(set(keys)) != len(keys):
        problems.append(f"'{where}.keys': expected distinct keys, got {keys}")
    elif not problems:  # one key a part of another, in either order: one value would overwrite the other
        for pair in itertools.combinations(keys, 2):
            parent, child = sorted(pair, key=len)
            if child.startswith(parent + "."):
                problems.append(
                    f"'{where}.keys': '{child}' is part of '{parent}'; expected keys that do not "
                    f"overlap (set '{child}' inside the values of '{parent}')"
                )
                break
    return tuple(keys), problems


def _axis_values(axis: dict, keys: tuple[str, ...], where: str) -> tuple[list, list[str]]:
    values = axis.get("values")
    if values is None:
        return [], [f"'{where}.values' is required but missing"]
    if not isinstance(values, list):
        return [], [f"'{where}.values': expected a list with one value per point, got {values!r}"]
    if not values:
        return [], [f"'{where}.values': expected at least one value, got an empty list (an empty axis has no runs)"]
    problems = []
    if len(keys) > 1:
        for i, v in enumerate(values):
            if not isinstance(v, list) or len(v) != len(keys):
                problems.append(
                    f"'{where}.values[{i}]': expected a list of {len(keys)} values "
                    f"(one per key of {list(keys)}), got {v!r}"
                )
    if not problems:
        seen: dict[str, int] = {}
        for i, v in enumerate(values):
            if (c := _canonical(v)) in seen:
                problems.append(
                    f"'{where}.values[{i}]': expected distinct values, got {v!r} again "
                    f"(also values[{seen[c]}]): it would give duplicate runs"
                )
            seen.setdefault(c, i)
    return values, problems


def _parse_axis(axis, i: int, names: set[str]) -> tuple[Axis | None, list[str]]:
    where = f"sweep.axes[{i}]"
    if not isinstance(axis, dict):
        return None, [f"'{where}': expected a table ([[sweep.axes]] with name, key and values), got {axis!r}"]
    problems = [
        f"unknown key '{where}.{k}'{did_you_mean(k, AXIS_KEYS)}; allowed keys here: {', '.join(AXIS_KEYS)}"
        for k in axis
        if k not in AXIS_KEYS
    ]
    name = axis.get("name")
    if name is None:
        problems.append(f"'{where}.name' is required but missing (the dimension name, e.g. \"mu\")")
    elif not isinstance(name, str) or not _DIM_NAME.fullmatch(name):
        problems.append(f"'{where}.name': expected a dimension name of letters, digits and '_', got {name!r}")
    elif name in RESERVED_NAMES:
        problems.append(
            f"'{where}.name': {name!r} is taken by the dataset"
            + (" (the replicate axis)" if name == SEED_DIM else "")
            + "; choose another name"
        )
    elif name in names:
        problems.append(f"'{where}.name': expected a name not used by another axis, got {name!r} again")
    keys, key_problems = _axis_keys(axis, where)
    values, value_problems = _axis_values(axis, keys, where) if keys else ([], [])
    problems += key_problems + value_problems
    labels = axis.get("labels")
    if values and not value_problems:
        if labels is None:
            labels, label_problems = _default_labels(keys, values, where)
        else:
            label_problems = _label_problems(labels, len(values), where)
        problems += label_problems
    if problems:
        return None, problems
    zipped = len(keys) > 1
    return Axis(name, keys, tuple(tuple(v) if zipped else v for v in values), tuple(labels)), []


def _seed_axis(section: dict, base_seed: int) -> tuple[Axis | None, list[str]]:
    if "replicates" in section and "seeds" in section:
        return None, ["'sweep': expected one of 'replicates' or 'seeds', got both"]
    if "replicates" in section:
        n = section["replicates"]
        if type(n) is not int or not 1 <= n <= MAX_RUNS:
            return None, [f"'sweep.replicates': expected an integer in [1, {MAX_RUNS}], got {n!r}"]
        if base_seed + n > SEED_LIMIT:
            return None, [
                f"'sweep.replicates': the seeds experiment.seed + 0 .. {n - 1} = {base_seed} .. "
                f"{base_seed + n - 1} must stay below 2**63 (results store the seed as a 64-bit integer)"
            ]
        seeds = [base_seed + i for i in range(n)]
    elif "seeds" in section:
        seeds = section["seeds"]
        if (
            not isinstance(seeds, list)
            or not seeds
            or any(type(s) is not int or not 0 <= s < SEED_LIMIT for s in seeds)
        ):
            return None, [
                f"'sweep.seeds': expected a non-empty list of integers with 0 <= seed < 2**63 "
                f"(results store the seed as a 64-bit integer), got {_short(seeds)}"
            ]
        if len(set(seeds)) != len(seeds):
            return None, [f"'sweep.seeds': expected distinct seeds, got {seeds}"]
    else:
        return None, []
    return Axis(SEED_DIM, ("seed",), tuple(seeds), tuple(seeds)), []


def _conflicts(axes: Sequence[Axis]) -> list[str]:
    """Two axes setting the same key, or one a part of the other, would overwrite each other."""
    problems = []
    owned = [(key, axis.name) for axis in axes for key in axis.keys]
    for (k1, a1), (k2, a2) in itertools.combinations(owned, 2):
        if a1 != a2 and (k1 == k2 or k2.startswith(k1 + ".") or k1.startswith(k2 + ".")):
            problems.append(
                f"axes '{a1}' and '{a2}' conflict: both set '{min(k1, k2, key=len)}'"
                + ("" if k1 == k2 else f" ('{max(k1, k2, key=len)}' is part of it)")
            )
    return problems


def parse_sweep(section, base_seed: int = 0) -> tuple[Axis, ...]:
    """The axes of a ``[sweep]`` section, seed axis last; ConfigError (without source) listing all problems."""
    axes, problems = sweep_axes(section, base_seed)
    if problems:
        raise ConfigError(problems)
    return axes


def sweep_axes(section, base_seed: int = 0) -> tuple[tuple[Axis, ...], list[str]]:
    """The axes of a ``[sweep]`` section that parse (seed axis last), and every problem of the section.

    With problems, the axes are those that can still be expanded (none that conflict, none past MAX_RUNS),
    so that their runs' values are checked in the same round.
    """
    if not isinstance(section, dict):
        return (), [f"'sweep' must be a table (a [sweep] section), got {section!r}"]
    problems = [
        f"unknown key 'sweep.{k}'{did_you_mean(k, SWEEP_KEYS)}; allowed keys here: {', '.join(SWEEP_KEYS)}"
        + (ZIP_HINT if k == "zip" else "")
        for k in section
        if k not in SWEEP_KEYS
    ]
    raw_axes = section.get("axes", [])
    if not isinstance(raw_axes, list):
        problems.append(f"'sweep.axes': expected a list of tables ([[sweep.axes]] sections), got {raw_axes!r}")
        raw_axes = []
    axes: list[Axis] = []
    for i, raw in enumerate(raw_axes):
        axis, axis_problems = _parse_axis(raw, i, {a.name for a in axes})
        problems += axis_problems
        if axis is not None:
            axes.append(axis)
    seed_axis, seed_problems = _seed_axis(section, base_seed)
    problems += seed_problems
    if seed_axis is not None:
        axes.append(seed_axis)
    if not raw_axes and seed_axis is None and not problems:
        problems.append(
            "'sweep': expected at least one axis ([[sweep.axes]]) or replicates/seeds; remove [sweep] for a single run"
        )
    conflicts = _conflicts(axes)
    problems += conflicts
    size = 1
    for axis in axes:
        size *= len(axis.labels)
    if size > MAX_RUNS:
        problems.append(f"'sweep': expected at most {MAX_RUNS} runs, got {size}")
    if conflicts or size > MAX_RUNS:
        return (), problems
    return tuple(axes), problems


# --- expansion -----------------------------------------------------------------------


def _point_data(base: dict, axes: Sequence[Axis], index: tuple[int, ...]) -> dict:
    data = base
    for axis, i in zip(axes, index):
        for key, value in axis.settings(i):
            data = merge_overrides(data, nested(key, value))
    return data


def _coords_text(coords: dict) -> str:
    return " ".join(f"{k}={v}" for k, v in coords.items())


def _where(failing: list[dict], shape: dict[str, int], total: int) -> str:
    """Which runs a problem occurs in: 'the 12 runs where M=-1.0' when the failing runs are exactly those."""
    if len(failing) == total:
        return ""
    common = {k: v for k, v in failing[0].items() if all(c[k] == v for c in failing)}
    matching = total
    for k in common:
        matching //= shape[k]
    if common and matching == len(failing):
        return f" (in the {len(failing)} run{'s' if len(failing) > 1 else ''} where {_coords_text(common)})"
    if len(failing) == 1:
        return f" (in run {_coords_text(failing[0])})"
    more = f" and {len(failing) - 2} more" if len(failing) > 2 else ""
    return f" (in {len(failing)} of {total} runs: {'; '.join(map(_coords_text, failing[:2]))}{more})"


def _grouped(problems: dict[str, list[dict]], axes: Sequence[Axis], total: int) -> list[str]:
    """One line per distinct problem, naming the runs it occurs in."""
    shape = {a.name: len(a.labels) for a in axes}
    return [problem + _where(failing, shape, total) for problem, failing in problems.items()]


def expand(base: dict, axes: Sequence[Axis]) -> Sweep:
    """Every point of the product of ``axes`` as a validated run; ConfigError lists all problems."""
    shape = [len(a.labels) for a in axes]
    problems: dict[str, list[dict]] = {}
    runs: list[PlannedRun] = []
    first_of: dict[str, PlannedRun] = {}
    duplicates: list[str] = []
    total = 1
    for n in shape:
        total *= n
    for index in itertools.product(*map(range, shape)):
        coords = {a.name: a.labels[i] for a, i in zip(axes, index)}
        try:
            config = RunConfig.model_validate(_point_data(base, axes, index))
        except Exception as err:  # noqa: BLE001 - ValidationError, or a TypeError from junk a merge cannot take
            messages = format_validation_error(err) if hasattr(err, "errors") else [f"invalid value: {err}"]
            for message in messages:
                problems.setdefault(message, []).append(coords)
            continue
        run = PlannedRun(tuple(index), coords, config, run_id(config))
        if (other := first_of.get(run.run_id)) is not None:
            duplicates.append(
                f"duplicate runs: {other.label} and {run.label} resolve to the same configuration "
                f"(id {run.run_id}); an axis value changes nothing there"
            )
        first_of.setdefault(run.run_id, run)
        runs.append(run)
    messages = _grouped(problems, axes, total) + duplicates[:10]
    if len(duplicates) > 10:
        messages.append(f"... and {len(duplicates) - 10} more duplicate runs")
    if messages:
        raise ConfigError(messages)
    return Sweep(tuple(axes), tuple(runs))
