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

import dataclasses
import errno
import os
import re
import stat
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..sweep.designs import expand_design, parse_design
from ..sweep.explore import Explorer, Search, check_probes, parse_explore
from ..sweep.plan import Sweep, expand, parse_sweep
from ..sweep.study import Study, study_from_section
from .scenes import merge_overrides, scene_defaults, scene_names
from .schema import CONFIG_SECTIONS, SEED_LIMIT, SEED_RANGE_TEXT, RunConfig
from .messages import ConfigError, did_you_mean
from .resources import memory_problems

SECTIONS = ("experiment", *CONFIG_SECTIONS, "sweep", "study", "explore", "trackers")
EXPERIMENT_KEYS = ("name", "description", "scene", "seed")
# Reading limits, checked before parsing (size) and before validation (depth): an experiment file holds
# settings, never data, and no setting nests deeper than a zipped axis of tables (~6 levels).
MAX_FILE_BYTES = 1 << 20
MAX_DEPTH = 32
MAX_DESCRIPTION = 2000
RESULTS_ROOT = Path("results")
SAFE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")
# the name is a folder name (results/<name>/) and a prefix of derived file names: file systems allow 255
# bytes a name, so a long one would fail only when the folder is made, after validation said "valid"
MAX_NAME = 100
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
    explore: Search | None = None  # an adaptive search (sweep.explore); its sweep holds the first probes
    overrides: tuple = ()  # (key, value) pairs of --set, applied to the file's document (config.overrides)
    trackers: tuple = ()  # py-pde trackers of every run ([trackers]: model.pypde_trackers), not in the run ids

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
    UTF-8, larger than MAX_FILE_BYTES (checked before parsing), nested deeper than
    MAX_DEPTH, or a TOML syntax error quoting tomllib's line/column and that line.
    """
    try:
        if problem := _not_regular_problem(path, kind):  # a FIFO would block the open itself, a device the read
            raise ConfigError([problem], str(path))
        with _open_regular(path) as handle:  # read at most one byte past the limit: a huge file is never loaded
            data = handle.read(MAX_FILE_BYTES + 1)
        if len(data) > MAX_FILE_BYTES:
            raise ConfigError([_size_problem(path, kind)], str(path))
        text = data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")  # as read_text's universal newlines
    except FileNotFoundError:
        raise ConfigError([f"{kind} file not found"], str(path)) from None
    except UnicodeDecodeError as err:
        raise ConfigError([f"not UTF-8 text ({err.reason} at byte {err.start})"], str(path)) from None
    except OSError as err:
        raise ConfigError([f"cannot read {kind} file: {err.strerror or err}"], str(path)) from None
    try:
        document = tomllib.loads(text)
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise ConfigError([_depth_text(kind)], str(path)) from None
    except tomllib.TOMLDecodeError as err:
        problem = f"TOML syntax error: {err}"
        where = _TOML_POSITION.search(str(err))
        lines = text.splitlines()
        if where and 0 < int(where.group(1)) <= len(lines):
            problem += f"\n    {lines[int(where.group(1)) - 1].strip()}"
        raise ConfigError([problem], str(path)) from None
    if problem := depth_problem(document, kind):
        raise ConfigError([problem], str(path))
    return text, document


def _not_regular_problem(path: Path, kind: str) -> str | None:
    """Why ``path`` (followed through symlinks) is not a regular file, from its stat alone (nothing is opened)."""
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        return None  # the open says "not found"
    except OSError:
        return None  # the open says why
    if stat.S_ISDIR(mode):
        return f"cannot read {kind} file: it is a folder"
    if not stat.S_ISREG(mode):
        what = "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "a device" \
            if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "not a regular file"
        return f"expected a regular {kind} file, got {what}"
    return None


def _open_regular(path: Path):
    """``path`` opened for binary reading, refused if it is not a regular file (swapped in since its stat).

    O_NONBLOCK: the open of a FIFO returns at once instead of waiting for a writer, so fstat can refuse it.
    """
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, "not a regular file")
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def _size_problem(path: Path, kind: str) -> str:
    try:
        size = path.stat().st_size
    except OSError:
        size = 0
    size = f"{size} bytes" if size > MAX_FILE_BYTES else f"more than {MAX_FILE_BYTES} bytes"  # e.g. a device
    return (f"{kind} file too large: {size}; the limit is {MAX_FILE_BYTES} bytes (1 MiB), checked before "
            f"parsing ({kind} files hold settings, not data)")


def _depth_text(kind: str) -> str:
    return (f"{kind} file nests arrays or tables more than {MAX_DEPTH} levels deep; the limit is {MAX_DEPTH} "
            f"(no setting needs more than about 6)")


def depth_problem(document, kind: str = "experiment") -> str | None:
    """Why ``document`` nests too deeply (more than MAX_DEPTH tables/lists), or None; iterative, never recursing."""
    stack = [(document, 0)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, dict):
            children = value.values()
        elif isinstance(value, list):
            children = value
        else:
            continue
        if depth > MAX_DEPTH:  # the document is depth 0, a section 1, a list in it 2, ...
            return _depth_text(kind)
        stack.extend((child, depth + 1) for child in children)
    return None


def _section_problems(document: dict) -> list[str]:
    """Top-level keys must be the known sections, each a table."""
    problems = []
    for key, value in document.items():
        if key not in SECTIONS:
            problems.append(f"unknown section [{key}]{did_you_mean(key, SECTIONS, '[{}]')}; "
                            f"allowed sections: {', '.join(f'[{s}]' for s in SECTIONS)}")
        elif not isinstance(value, dict):
            problems.append(f"'{key}' must be a table (a [{key}] section), got {value!r}")
    if "experiment" not in document:
        problems.append("missing section [experiment] (it needs at least name = \"...\" and scene = \"...\")")
    return problems


def _name_problem(name) -> str | None:
    if not isinstance(name, str):
        return f"'experiment.name': expected a string, got {name!r}"
    if len(name) > MAX_NAME:
        return (f"'experiment.name': expected at most {MAX_NAME} characters (it names the results folder), "
                f"got {len(name)}")
    if not SAFE_NAME.fullmatch(name):
        return (f"'experiment.name': expected a folder name of letters, digits, '-', '_' and '.' "
                f"(no '/', not starting with '.'), got {name!r}")
    return None


def _scene_problem(scene) -> str | None:
    if not isinstance(scene, str):
        return f"'experiment.scene': expected a string, got {scene!r}"
    if scene not in scene_names():
        return (f"'experiment.scene': unknown scene {scene!r}{did_you_mean(scene, scene_names())}; "
                f"expected one of: {', '.join(scene_names())}")
    return None


def _header_problems(header: dict) -> list[str]:
    """Check [experiment] here: RunConfig would name its keys 'name', 'seed' without the section."""
    problems = [f"unknown key 'experiment.{key}'{did_you_mean(key, EXPERIMENT_KEYS)}; "
                f"allowed keys here: {', '.join(EXPERIMENT_KEYS)}"
                for key in header if key not in EXPERIMENT_KEYS]
    for key, check in (("name", _name_problem), ("scene", _scene_problem)):
        if key not in header:
            problems.append(f"'experiment.{key}' is required but missing")
        elif problem := check(header[key]):
            problems.append(problem)
    seed = header.get("seed", 0)
    if type(seed) is not int or not 0 <= seed < SEED_LIMIT:
        problems.append(f"'experiment.seed': expected {SEED_RANGE_TEXT}, got {seed!r}")
    description = header.get("description", "")
    if not isinstance(description, str):
        problems.append(f"'experiment.description': expected a string, got {description!r}")
    elif len(description) > MAX_DESCRIPTION:
        problems.append(f"'experiment.description': expected at most {MAX_DESCRIPTION} characters, got "
                        f"{len(description)} (notes longer than that belong in a file next to the experiment)")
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
        section = document.get("sweep")
        if isinstance(section, dict) and "design" in section:  # a sampling design (sweep.designs)
            sweep, record = expand_design(_base(header, document), parse_design(section, header.get("seed", 0)))
            return dataclasses.replace(sweep, design=record)
        axes = parse_sweep(section, header.get("seed", 0)) if "sweep" in document else ()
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
    if problem := depth_problem(document):
        raise ConfigError([problem], source)
    problems = _section_problems(document)
    header = document.get("experiment")
    if isinstance(header, dict):
        problems += _header_problems(header)
    if problems:
        raise ConfigError(problems, source)
    common = {"path": path, "text": text, "name": header["name"], "description": header.get("description", ""),
              "scene": header["scene"]}
    if "trackers" in document:
        from ..model.pypde_trackers import parse_trackers  # imports py-pde: only for files that name trackers

        common["trackers"], problems = parse_trackers(document["trackers"])
        if problems:
            raise ConfigError(problems, source)
    designs = [s for s in ("sweep", "study", "explore") if s in document]
    if len(designs) > 1:
        raise ConfigError([f"sections {' and '.join(f'[{s}]' for s in designs)}: a file has one design: a sweep, a "
                           f"study or a search; put the others in files of their own"], source)
    if "study" in document:
        study = study_from_section(document, _base(header, document), header, path, text)
        return Experiment(**common, sweep=study.sweep(), study=study)
    if "explore" in document:
        try:
            search = parse_explore(document["explore"], _base(header, document), header.get("seed", 0))
            check_probes(search)
        except ConfigError as err:
            raise ConfigError(err.problems, source) from None
        first = Explorer(None, search, None, None, None)
        for i in range(len(search.over_values)):
            for value in search.bracket:
                for rep in range(search.replicates):
                    first._point(i, search.to_scale(value), rep)
        from ..sweep.plan import points_sweep

        return Experiment(**common, sweep=points_sweep("probe", first.points), explore=search)
    return Experiment(**common, sweep=_sweep(header, document, source))




def load_experiment(path, overrides=()) -> Experiment:
    """Read and fully validate an experiment file (nothing runs, nothing is written).

    ``overrides``: ``["params.mu=100", ...]`` or (key, value) pairs, applied to the
    document before validation (``config.overrides``); problems they cause name them.
    Also refuses runs that need more memory than this machine has (``resources``):
    a check of where the file is loaded, so not part of ``experiment_from_document``,
    which also reads back the experiments of results made elsewhere.
    """
    from .overrides import apply_overrides, blame, parse_overrides

    path = Path(path)
    text, document = read_toml(path, "experiment")
    pairs = ()
    if overrides:
        pairs = tuple(parse_overrides(overrides) if all(isinstance(o, str) for o in overrides) else overrides)
        document = apply_overrides(document, pairs, SECTIONS)
    try:
        experiment = experiment_from_document(document, path, text)
    except ConfigError as err:
        raise (blame(err, pairs) if pairs else err) from None
    if problems := memory_problems(run.config for run in experiment.sweep.unique_runs):
        raise ConfigError(problems, str(path))
    return dataclasses.replace(experiment, overrides=pairs) if pairs else experiment
