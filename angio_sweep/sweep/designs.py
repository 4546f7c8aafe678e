"""Sampling designs: ``[sweep] design = "lhs" | "morris" | "sobol"`` over parameter ranges, as a points sweep.

A grid sweep answers "what happens at these points"; a sampling design asks
which parameters matter. The samples come from SALib (the well-kept library
for this: Latin hypercube, Morris elementary-effect trajectories, Saltelli's
scheme for Sobol indices), so that the sampler and the estimators
(``analysis.sensitivity``) are the same code. Each sample is a run like any
other: a stable id, resumable, locked, on any backend, opened by ``open_sweep``
along a ``sample`` dimension with the sampled values as coordinates::

    [sweep]
    design = "morris"       # lhs | morris | sobol
    samples = 10            # lhs: samples; morris: trajectories r (runs = r (k + 1)); sobol: N (runs = N (k + 2))
    levels = 4              # morris only: grid levels (default 4)
    seed = 0                # the design's seed (default: the experiment's seed); the same seed, the same design

    [[sweep.ranges]]
    key = "params.mu"
    bounds = [1.0, 100.0]   # default: the parameter's sampling range in the parameter table
    scale = "log"           # linear (default) or log: uniform in log(value)

Every sample uses the experiment's seed for the cells and the noise (common
random numbers: the samples differ by their parameters alone). The design
(the SALib problem, its samples in the sampled scale, the kind and seed) is
kept in the folder's manifest, so that an analysis needs nothing but the folder.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..config.errors import ConfigError, did_you_mean
from ..config.messages import format_validation_error
from ..config.scenes import merge_overrides, nested
from ..config.schema import RunConfig
from ..model.params import PARAMS
from .plan import Sweep, key_problem, points_sweep

DESIGNS = ("lhs", "morris", "sobol")
DESIGN_KEYS = ("design", "samples", "levels", "seed", "ranges")
RANGE_KEYS = ("key", "bounds", "scale")
SAMPLE_DIM = "sample"
MAX_SAMPLES = 100_000


def default_bounds(key: str) -> tuple[float, float] | None:
    """The sampling range of a model parameter (``params.<name>``) from the parameter table, or None."""
    parts = key.split(".")
    if len(parts) == 2 and parts[0] == "params" and parts[1] in PARAMS:
        return PARAMS[parts[1]].sample_range
    return None


def _range_problems(raw, i: int) -> tuple[dict | None, list[str]]:
    where = f"sweep.ranges[{i}]"
    if not isinstance(raw, dict):
        return None, [f"'{where}': expected a table with key (and bounds, scale), got {raw!r}"]
    problems = [
        f"unknown key '{where}.{k}'{did_you_mean(k, RANGE_KEYS)}; allowed keys here: {', '.join(RANGE_KEYS)}"
        for k in raw
        if k not in RANGE_KEYS
    ]
    key = raw.get("key")
    if key is None:
        return None, problems + [f"'{where}.key' is required but missing (e.g. \"params.mu\")"]
    if (why := key_problem(key)) is not None:
        return None, problems + [f"'{where}.key': {why}"]
    scale = raw.get("scale", "linear")
    if scale not in ("linear", "log"):
        problems.append(f'\'{where}.scale\': expected "linear" or "log", got {scale!r}')
    bounds = raw.get("bounds", default_bounds(key))
    if bounds is None:
        problems.append(
            f"'{where}.bounds' is required for {key!r} (the parameter table gives ranges for params.* only)"
        )
    elif (
        (not isinstance(bounds, list) and not isinstance(bounds, tuple))
        or len(bounds) != 2
        or not all(isinstance(b, (int, float)) and not isinstance(b, bool) and math.isfinite(b) for b in bounds)
    ):
        problems.append(f"'{where}.bounds': expected [low, high], two finite numbers, got {bounds!r}")
    elif not bounds[0] < bounds[1]:
        problems.append(f"'{where}.bounds': expected low < high, got {list(bounds)}")
    elif scale == "log" and bounds[0] <= 0:
        problems.append(f"'{where}.bounds': a log scale needs low > 0, got {list(bounds)}")
    if problems:
        return None, problems
    return {"key": key, "bounds": [float(bounds[0]), float(bounds[1])], "scale": scale}, []


def _count(section: dict, name: str, default: int | None, lo: int) -> tuple[int | None, list[str]]:
    value = section.get(name, default)
    if value is None:
        return None, [f"'sweep.{name}' is required but missing (an integer >= {lo})"]
    if type(value) is not int or value < lo:
        return None, [f"'sweep.{name}': expected an integer >= {lo}, got {value!r}"]
    return value, []


def parse_design(section: dict, base_seed: int = 0) -> dict:
    """The design of a ``[sweep]`` section with ``design = ...``; ConfigError (without source) listing all problems."""
    problems = [
        f"unknown key 'sweep.{k}'{did_you_mean(k, DESIGN_KEYS)}; a sampling design takes: {', '.join(DESIGN_KEYS)}"
        for k in section
        if k not in DESIGN_KEYS
    ]
    kind = section.get("design")
    if kind not in DESIGNS:
        problems.append(f"'sweep.design': expected one of {', '.join(DESIGNS)}, got {kind!r}")
    samples, p = _count(section, "samples", None, 2 if kind == "lhs" else 1)
    problems += p
    levels, p = _count(section, "levels", 4, 2)
    problems += p
    if "levels" in section and kind != "morris":
        problems.append("'sweep.levels' applies to design = \"morris\" only")
    seed = section.get("seed", base_seed)
    if type(seed) is not int or not 0 <= seed < 2**32:
        problems.append(f"'sweep.seed': expected an integer in [0, 2**32), got {seed!r}")
    raw_ranges = section.get("ranges")
    ranges = []
    if not isinstance(raw_ranges, list) or not raw_ranges:
        problems.append(
            "'sweep.ranges': expected at least one [[sweep.ranges]] table (key, and bounds or the "
            "parameter table's range)"
        )
    else:
        for i, raw in enumerate(raw_ranges):
            parsed, p = _range_problems(raw, i)
            problems += p
            if parsed is not None:
                ranges.append(parsed)
        keys = [r["key"] for r in ranges]
        for i, key in enumerate(keys):
            for other in keys[:i]:
                if key == other or key.startswith(other + ".") or other.startswith(key + "."):
                    problems.append(
                        f"'sweep.ranges[{i}].key': {key!r} conflicts with {other!r} (set by an earlier range)"
                    )
    if kind == "sobol" and samples is not None and samples & (samples - 1):
        problems.append(f"'sweep.samples': Saltelli's scheme wants a power of 2 for design = \"sobol\", got {samples}")
    if not problems and _size(kind, samples, len(ranges)) > MAX_SAMPLES:
        problems.append(f"'sweep': expected at most {MAX_SAMPLES} samples, got {_size(kind, samples, len(ranges))}")
    if problems:
        raise ConfigError(problems)
    return {"kind": kind, "samples": samples, "levels": levels, "seed": seed, "ranges": ranges}


def _size(kind: str, samples: int, k: int) -> int:
    return {"lhs": samples, "morris": samples * (k + 1), "sobol": samples * (k + 2)}[kind]


def coordinate_names(keys: Sequence[str]) -> list[str]:
    """A coordinate name per sampled key: its last part (``mu``), or the whole key with '_' if that repeats."""
    last = [k.split(".")[-1] for k in keys]
    return [name if last.count(name) == 1 else key.replace(".", "_") for name, key in zip(last, keys)]


def problem(design: dict) -> dict:
    """The SALib problem: names, and bounds in the sampled scale (log10 of the value for a log range)."""
    names = coordinate_names([r["key"] for r in design["ranges"]])
    bounds = [
        [math.log10(lo), math.log10(hi)] if r["scale"] == "log" else [lo, hi]
        for r, (lo, hi) in zip(design["ranges"], (r["bounds"] for r in design["ranges"]))
    ]
    return {"num_vars": len(names), "names": names, "bounds": bounds}


def sample(design: dict) -> np.ndarray:
    """The design's samples in the sampled scale, one row per run; the same design and seed, the same rows."""
    from SALib.sample import latin, morris, sobol  # deferred: SALib imports pandas and matplotlib

    prob = problem(design)
    kind, n, seed = design["kind"], design["samples"], design["seed"]
    if kind == "lhs":
        return latin.sample(prob, n, seed=seed)
    if kind == "morris":
        return morris.sample(prob, n, num_levels=design["levels"], seed=seed)
    return sobol.sample(prob, n, calc_second_order=False, seed=seed)


def values(design: dict, rows: np.ndarray) -> np.ndarray:
    """Sampled-scale rows as parameter values."""
    out = np.array(rows, dtype=float, copy=True)
    for j, r in enumerate(design["ranges"]):
        if r["scale"] == "log":
            out[:, j] = 10.0 ** out[:, j]
    return out


def expand_design(base: dict, design: dict) -> tuple[Sweep, dict]:
    """Every sample of ``design`` as a validated run of a points sweep along ``sample``; (sweep, manifest record)."""
    rows = sample(design)
    vals = values(design, rows)
    keys = [r["key"] for r in design["ranges"]]
    names = coordinate_names(keys)
    points, problems = [], {}
    for i, row in enumerate(vals):
        data = base
        for key, value in zip(keys, row):
            data = merge_overrides(data, nested(key, float(value)))
        coords = dict(zip(names, map(float, row)))
        try:
            config = RunConfig.model_validate(data)
        except Exception as err:  # noqa: BLE001 - ValidationError, or junk a merge cannot take
            for message in format_validation_error(err) if hasattr(err, "errors") else [f"invalid value: {err}"]:
                problems.setdefault(message, []).append(i)
            continue
        label = " ".join(f"{n}={v:.4g}" for n, v in coords.items())
        points.append((config, coords, f"sample {i}: {label}", None))
    if problems:
        raise ConfigError(
            [
                f"{message} (in {len(where)} of {len(vals)} samples, e.g. sample {where[0]}: "
                f"{dict(zip(names, vals[where[0]].round(6).tolist()))}; narrow sweep.ranges)"
                for message, where in problems.items()
            ]
        )
    record = {**design, "problem": problem(design), "rows": rows.tolist()}
    return points_sweep(SAMPLE_DIM, points), record


def design_of(manifest: dict) -> dict | None:
    """The design record a folder's manifest keeps (None for grid sweeps and studies)."""
    return manifest.get("design")


def design_text(record: dict[str, Any]) -> str:
    """``morris, 10 trajectories over mu (log 1..100), a1 (5..20): 30 runs``."""
    parts = [
        f"{n} ({'log ' if r['scale'] == 'log' else ''}{r['bounds'][0]:g}..{r['bounds'][1]:g})"
        for n, r in zip(record["problem"]["names"], record["ranges"])
    ]
    what = {"lhs": "samples", "morris": "trajectories", "sobol": "base samples"}[record["kind"]]
    return f"{record['kind']}, {record['samples']} {what} over {', '.join(parts)}: {len(record['rows'])} runs"
