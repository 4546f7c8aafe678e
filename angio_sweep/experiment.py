"""TOML experiment files: load and validate them into RunConfigs, run them to disk.

An experiment file names a scene and overrides parts of it::

    [experiment]
    name = "tumour"        # results go to results/<name>/
    scene = "tumour"       # one of scenes.scene_names()
    seed = 0               # optional
    description = "..."    # optional

    [params]               # then any RunConfig section, 1:1
    mu = 100

Everything is checked before anything runs, and every problem is reported as a
ConfigError that starts with the file path and names the key path. An
Experiment holds a list of runs so that sweeps (a future ``[sweep]`` section)
can expand one file into many RunConfigs without changing the runner.
"""

from __future__ import annotations

import difflib
import logging
import re
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from . import __version__
from .config import ConfigError, RunConfig, validate_run_config
from .scenes import merge_overrides, scene_defaults, scene_names
from .storage import open_run, run_id, write_run

_logger = logging.getLogger(__name__)

CONFIG_SECTIONS = ("params", "vegf", "cells", "grid", "time", "stepper", "noise", "output", "checks")
SECTIONS = ("experiment", *CONFIG_SECTIONS)
RESERVED_SECTIONS = ("sweep",)
EXPERIMENT_KEYS = ("name", "description", "scene", "seed")
RESULTS_ROOT = Path("results")
_SAFE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")
_TOML_POSITION = re.compile(r"at line (\d+), column (\d+)")


@dataclass(frozen=True)
class Experiment:
    """A validated experiment file: its text (kept for provenance) and the runs it asks for."""

    path: Path
    text: str
    name: str
    description: str
    scene: str
    runs: list[RunConfig]

    def output_dir(self, out_dir=None) -> Path:
        """``out_dir`` if given, else results/<name>/ under the current directory."""
        return Path(out_dir) if out_dir is not None else RESULTS_ROOT / self.name


@dataclass(frozen=True)
class RunOutcome:
    """What happened to one run: enough for a one-line report without reopening the file."""

    run_id: str
    path: Path
    status: str
    wall_time: float
    failure_reason: str = ""
    skipped: bool = False


# --- reading and checking ------------------------------------------------------------


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(["experiment file not found"], str(path)) from None
    except UnicodeDecodeError as err:
        raise ConfigError([f"not UTF-8 text ({err.reason} at byte {err.start})"], str(path)) from None
    except OSError as err:
        raise ConfigError([f"cannot read experiment file: {err.strerror or err}"], str(path)) from None


def _parse_toml(text: str, source: str) -> dict:
    """The TOML document; a syntax error quotes tomllib's line/column and the offending line."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        problem = f"TOML syntax error: {err}"
        where = _TOML_POSITION.search(str(err))
        lines = text.splitlines()
        if where and 0 < int(where.group(1)) <= len(lines):
            problem += f"\n    {lines[int(where.group(1)) - 1].strip()}"
        raise ConfigError([problem], source) from None


def _suggest(word: str, choices, fmt: str = "'{}'") -> str:
    """' (did you mean ...?)' for the closest choice, or ''."""
    hint = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {fmt.format(hint[0])}?)" if hint else ""


def _section_problems(document: dict) -> list[str]:
    """Top-level keys must be the known sections, each a table."""
    problems = []
    for key, value in document.items():
        if key in RESERVED_SECTIONS:
            problems.append(f"section [{key}] is reserved for parameter sweeps, which angio-sweep "
                            f"{__version__} does not support yet; remove it and run one configuration per file")
        elif key not in SECTIONS:
            problems.append(f"unknown section [{key}]{_suggest(key, SECTIONS, '[{}]')}; "
                            f"allowed sections: {', '.join(f'[{s}]' for s in SECTIONS)}")
        elif not isinstance(value, dict):
            problems.append(f"'{key}' must be a table (a [{key}] section), got {value!r}")
    if "experiment" not in document:
        problems.append("missing section [experiment] (it needs at least name = \"...\" and scene = \"...\")")
    return problems


def _name_problem(name) -> str | None:
    if not isinstance(name, str):
        return f"'experiment.name': expected a string, got {name!r}"
    if not _SAFE_NAME.fullmatch(name):
        return (f"'experiment.name': expected a folder name of letters, digits, '-', '_' and '.' "
                f"(no '/', not starting with '.'), got {name!r}")
    return None


def _scene_problem(scene) -> str | None:
    if not isinstance(scene, str):
        return f"'experiment.scene': expected a string, got {scene!r}"
    if scene not in scene_names():
        return (f"'experiment.scene': unknown scene {scene!r}{_suggest(scene, scene_names())}; "
                f"expected one of: {', '.join(scene_names())}")
    return None


def _header_problems(header: dict) -> list[str]:
    """Check [experiment] here: RunConfig would name its keys 'name', 'seed' without the section."""
    problems = [f"unknown key 'experiment.{key}'{_suggest(key, EXPERIMENT_KEYS)}; "
                f"allowed keys here: {', '.join(EXPERIMENT_KEYS)}"
                for key in header if key not in EXPERIMENT_KEYS]
    for key, check in (("name", _name_problem), ("scene", _scene_problem)):
        if key not in header:
            problems.append(f"'experiment.{key}' is required but missing")
        elif problem := check(header[key]):
            problems.append(problem)
    seed = header.get("seed", 0)
    if type(seed) is not int or seed < 0:
        problems.append(f"'experiment.seed': expected an integer >= 0, got {seed!r}")
    if not isinstance(header.get("description", ""), str):
        problems.append(f"'experiment.description': expected a string, got {header['description']!r}")
    return problems


def _interval_problems(config: RunConfig) -> list[str]:
    """Output intervals must be whole multiples of dt (simulate.run would otherwise stop mid-experiment)."""
    problems = []
    dt = config.time.dt
    for key in ("field_interval", "cell_interval"):
        interval = getattr(config.output, key)
        ratio = interval / dt
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
            problems.append(f"'output.{key}' = {interval}: expected a whole multiple of time.dt = {dt}")
    return problems


def _run_configs(header: dict, document: dict, source: str) -> list[RunConfig]:
    """The runs of the file: the scene's defaults with the file's sections merged in.

    One run for now; a sweep will expand ``overrides`` into one dict per point here.
    """
    overrides = {key: document[key] for key in CONFIG_SECTIONS if key in document}
    overrides["name"] = header["name"]
    if "seed" in header:
        overrides["seed"] = header["seed"]
    config = validate_run_config(merge_overrides(scene_defaults(header["scene"]), overrides), source=source)
    if problems := _interval_problems(config):
        raise ConfigError(problems, source)
    return [config]


def load_experiment(path) -> Experiment:
    """Read and fully validate an experiment file (nothing runs, nothing is written)."""
    path = Path(path)
    source = str(path)
    text = _read_text(path)
    document = _parse_toml(text, source)
    problems = _section_problems(document)
    header = document.get("experiment")
    if isinstance(header, dict):
        problems += _header_problems(header)
    if problems:
        raise ConfigError(problems, source)
    return Experiment(path=path, text=text, name=header["name"], description=header.get("description", ""),
                      scene=header["scene"], runs=_run_configs(header, document, source))


# --- running -------------------------------------------------------------------------


def _outcome(rid: str, path: Path, attrs: dict, skipped: bool) -> RunOutcome:
    return RunOutcome(run_id=rid, path=path, status=str(attrs.get("status", "unknown")),
                      wall_time=float(attrs.get("wall_time", float("nan"))),
                      failure_reason=str(attrs.get("failure_reason", "")), skipped=skipped)


def _completed_result(rid: str, path: Path) -> RunOutcome | None:
    """The outcome recorded in an existing completed file, or None if the run must (re)run.

    A failed or unreadable file is run again: the failure may have been transient.
    """
    if not path.is_file():
        return None
    try:
        with open_run(path) as ds:
            attrs = dict(ds.attrs)
    except (OSError, ValueError):
        return None
    return _outcome(rid, path, attrs, skipped=True) if attrs.get("status") == "completed" else None


def _run_one(experiment: Experiment, config: RunConfig, folder: Path, overwrite: bool) -> RunOutcome:
    from .simulate import run  # deferred: importing py-pde takes a while and validation needs none of it

    rid = run_id(config)
    path = folder / f"{rid}.nc"
    if not overwrite and (done := _completed_result(rid, path)):
        return done
    ds = run(config)
    ds.attrs["experiment_file_text"] = experiment.text
    ds.attrs["experiment_file_path"] = str(experiment.path.resolve())
    write_run(ds, path)
    return _outcome(rid, path, ds.attrs, skipped=False)


def iter_runs(experiment: Experiment, out_dir=None, overwrite: bool = False) -> Iterator[RunOutcome]:
    """Run (or skip, if already complete) each run of ``experiment``, yielding as each finishes.

    The output folder is made first, so that an unwritable one fails before any computing.
    """
    folder = experiment.output_dir(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    for config in experiment.runs:
        yield _run_one(experiment, config, folder, overwrite)


def run_experiment_file(path, out_dir=None, overwrite: bool = False) -> list[Path]:
    """Validate, then run an experiment file; return the result files (failed runs included)."""
    experiment = load_experiment(path)
    paths = []
    for outcome in iter_runs(experiment, out_dir, overwrite):
        if outcome.status != "completed":
            _logger.warning("run %s %s: %s (recorded in %s)", outcome.run_id, outcome.status,
                            outcome.failure_reason, outcome.path)
        paths.append(outcome.path)
    return paths
