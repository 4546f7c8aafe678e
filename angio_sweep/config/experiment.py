"""TOML experiment files: read and validate them into a planned sweep of RunConfigs.

An experiment file names a scene and overrides parts of it::

    [experiment]
    name = "tumour"        # results go to results/<name>/
    scene = "tumour"       # one of scenes.scene_names()
    seed = 0               # optional (the first seed of sweep.replicates)
    description = "..."    # optional

    [params]               # then any RunConfig section, 1:1
    mu = 100

    [sweep]                # optional: axes of a sweep, see ``sweep.plan`` for the syntax
    replicates = 3

    [study]                # or: a study of the numerics (methods x dt x grid), see ``sweep.study``
    kind = "work-precision"

Everything is checked before anything runs, and every problem is reported as a
ConfigError that starts with the file path and names the key path. Running is
the runner's business (``sweep.runner``); loading never writes anything.
"""

from __future__ import annotations

import difflib
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..sweep.plan import Sweep, expand, parse_sweep
from ..sweep.study import Study, study_from_section
from .scenes import merge_overrides, scene_defaults, scene_names
from .schema import CONFIG_SECTIONS, RunConfig
from .messages import ConfigError

SECTIONS = ("experiment", *CONFIG_SECTIONS, "sweep", "study")
EXPERIMENT_KEYS = ("name", "description", "scene", "seed")
RESULTS_ROOT = Path("results")
SAFE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")
_TOML_POSITION = re.compile(r"at line (\d+), column (\d+)")


@dataclass(frozen=True)
class Experiment:
    """A validated experiment file: its text (kept for provenance) and the sweep it expands to.

    A file without ``[sweep]`` is a sweep with no axes and one run; a file with
    ``[study]`` is a sweep of the study's points, and ``study`` says how to
    analyse it.
    """

    path: Path
    text: str
    name: str
    description: str
    scene: str
    sweep: Sweep
    study: Study | None = None
    overrides: tuple = ()  # (key, value) pairs of --set, applied to the file's document (config.overrides)

    @property
    def runs(self) -> list[RunConfig]:
        return [run.config for run in self.sweep.runs]

    def output_dir(self, out_dir=None) -> Path:
        """``out_dir`` if given, else results/<name>/ under the current directory."""
        return Path(out_dir) if out_dir is not None else RESULTS_ROOT / self.name


# --- reading and checking ------------------------------------------------------------


def read_toml(path: Path, kind: str = "experiment") -> tuple[str, dict]:
    """The text and TOML document of a ``kind`` file (experiment or study).

    Every failure is a ConfigError naming the file: missing, unreadable, not
    UTF-8, or a TOML syntax error quoting tomllib's line/column and that line.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError([f"{kind} file not found"], str(path)) from None
    except UnicodeDecodeError as err:
        raise ConfigError([f"not UTF-8 text ({err.reason} at byte {err.start})"], str(path)) from None
    except OSError as err:
        raise ConfigError([f"cannot read {kind} file: {err.strerror or err}"], str(path)) from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        problem = f"TOML syntax error: {err}"
        where = _TOML_POSITION.search(str(err))
        lines = text.splitlines()
        if where and 0 < int(where.group(1)) <= len(lines):
            problem += f"\n    {lines[int(where.group(1)) - 1].strip()}"
        raise ConfigError([problem], str(path)) from None


def _suggest(word: str, choices, fmt: str = "'{}'") -> str:
    """' (did you mean ...?)' for the closest choice, or ''."""
    hint = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {fmt.format(hint[0])}?)" if hint else ""


def _section_problems(document: dict) -> list[str]:
    """Top-level keys must be the known sections, each a table."""
    problems = []
    for key, value in document.items():
        if key not in SECTIONS:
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
    if not SAFE_NAME.fullmatch(name):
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


def _base(header: dict, document: dict) -> dict:
    """Every run's starting point: the scene's defaults with the file's sections merged in."""
    overrides = {key: document[key] for key in CONFIG_SECTIONS if key in document}
    overrides["name"] = header["name"]
    if "seed" in header:
        overrides["seed"] = header["seed"]
    if "study" in document:  # a study sets these per run (its placement check says so if the file does)
        overrides.pop("stepper", None)
        for section, key in (("grid", "shape"), ("time", "dt")):
            if isinstance(overrides.get(section), dict):
                overrides[section] = {k: v for k, v in overrides[section].items() if k != key}
    return merge_overrides(scene_defaults(header["scene"]), overrides)


def _sweep(header: dict, document: dict, source: str) -> Sweep:
    """The runs of the file: each sweep point merged into the base."""
    try:
        axes = parse_sweep(document["sweep"], header.get("seed", 0)) if "sweep" in document else ()
        return expand(_base(header, document), axes)
    except ConfigError as err:
        raise ConfigError(err.problems, source) from None


def experiment_from_document(document: dict, path, text: str = "") -> Experiment:
    """Validate a parsed TOML document into an Experiment; ConfigError (naming ``path``) otherwise.

    Separate from reading so that property tests can feed it arbitrary documents.
    """
    path = Path(path)
    source = str(path)
    if not isinstance(document, dict):
        raise ConfigError([f"expected a TOML document (a table), got {type(document).__name__}"], source)
    problems = _section_problems(document)
    header = document.get("experiment")
    if isinstance(header, dict):
        problems += _header_problems(header)
    if problems:
        raise ConfigError(problems, source)
    common = {"path": path, "text": text, "name": header["name"], "description": header.get("description", ""),
              "scene": header["scene"]}
    if "study" in document:
        study = study_from_section(document, _base(header, document), header, path, text)
        return Experiment(**common, sweep=study.sweep(), study=study)
    return Experiment(**common, sweep=_sweep(header, document, source))


def load_experiment(path, overrides=()) -> Experiment:
    """Read and fully validate an experiment file (nothing runs, nothing is written).

    ``overrides``: ``["params.mu=100", ...]`` or (key, value) pairs, applied to the
    document before validation (``config.overrides``); problems they cause name them.
    """
    import dataclasses

    from .overrides import apply_overrides, blame, parse_overrides

    path = Path(path)
    text, document = read_toml(path, "experiment")
    if not overrides:
        return experiment_from_document(document, path, text)
    pairs = tuple(parse_overrides(overrides) if all(isinstance(o, str) for o in overrides) else overrides)
    document = apply_overrides(document, pairs, SECTIONS)
    try:
        experiment = experiment_from_document(document, path, text)
    except ConfigError as err:
        raise blame(err, pairs) from None
    return dataclasses.replace(experiment, overrides=pairs)
