"""TOML experiment files: read them (with limits) and check their sections and ``[experiment]`` header.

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

Every problem is a ConfigError that starts with the file path and names the
key path. Turning a checked document into a planned sweep is
``sweep.experiment``; reading never writes anything.
"""

from __future__ import annotations

import errno
import os
import re
import stat
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any, cast

from .errors import ConfigError, did_you_mean
from .scenes import scene_names
from .schema import CONFIG_SECTIONS, SEED_LIMIT, SEED_RANGE_TEXT

SECTIONS = ("experiment", *CONFIG_SECTIONS, "sweep", "study", "explore", "trackers")
EXPERIMENT_KEYS = ("name", "description", "scene", "seed")
# Reading limits, checked before parsing (size) and before validation (depth): an experiment file holds
# settings, never data, and no setting nests deeper than a zipped axis of tables (~6 levels).
MAX_FILE_BYTES = 1 << 20
MAX_DEPTH = 32
MAX_DESCRIPTION = 2000
SAFE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")
# the name is a folder name (results/<name>/) and a prefix of derived file names: file systems allow 255
# bytes a name, so a long one would fail only when the folder is made, after validation said "valid"
MAX_NAME = 100
_TOML_POSITION = re.compile(r"at line (\d+), column (\d+)")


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
        what = (
            "a FIFO"
            if stat.S_ISFIFO(mode)
            else "a socket"
            if stat.S_ISSOCK(mode)
            else "a device"
            if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "not a regular file"
        )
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
    size_text = f"{size} bytes" if size > MAX_FILE_BYTES else f"more than {MAX_FILE_BYTES} bytes"  # e.g. a device
    return (
        f"{kind} file too large: {size_text}; the limit is {MAX_FILE_BYTES} bytes (1 MiB), checked before "
        f"parsing ({kind} files hold settings, not data)"
    )


def _depth_text(kind: str) -> str:
    return (
        f"{kind} file nests arrays or tables more than {MAX_DEPTH} levels deep; the limit is {MAX_DEPTH} "
        f"(no setting needs more than about 6)"
    )


def depth_problem(document, kind: str = "experiment") -> str | None:
    """Why ``document`` nests too deeply (more than MAX_DEPTH tables/lists), or None; iterative, never recursing."""
    stack = [(document, 0)]
    while stack:
        value, depth = stack.pop()
        children: Iterable[Any]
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
            problems.append(
                f"unknown section [{key}]{did_you_mean(key, SECTIONS, '[{}]')}; "
                f"allowed sections: {', '.join(f'[{s}]' for s in SECTIONS)}"
            )
        elif not isinstance(value, dict):
            problems.append(f"'{key}' must be a table (a [{key}] section), got {value!r}")
    if "experiment" not in document:
        problems.append('missing section [experiment] (it needs at least name = "..." and scene = "...")')
    return problems


def _name_problem(name) -> str | None:
    if not isinstance(name, str):
        return f"'experiment.name': expected a string, got {name!r}"
    if len(name) > MAX_NAME:
        return (
            f"'experiment.name': expected at most {MAX_NAME} characters (it names the results folder), got {len(name)}"
        )
    if not SAFE_NAME.fullmatch(name):
        return (
            f"'experiment.name': expected a folder name of letters, digits, '-', '_' and '.' "
            f"(no '/', not starting with '.'), got {name!r}"
        )
    return None


def _scene_problem(scene) -> str | None:
    if not isinstance(scene, str):
        return f"'experiment.scene': expected a string, got {scene!r}"
    if scene not in scene_names():
        return (
            f"'experiment.scene': unknown scene {scene!r}{did_you_mean(scene, scene_names())}; "
            f"expected one of: {', '.join(scene_names())}"
        )
    return None


def _header_problems(header: dict) -> list[str]:
    """Check [experiment] here: RunConfig would name its keys 'name', 'seed' without the section."""
    problems = [
        f"unknown key 'experiment.{key}'{did_you_mean(key, EXPERIMENT_KEYS)}; "
        f"allowed keys here: {', '.join(EXPERIMENT_KEYS)}"
        for key in header
        if key not in EXPERIMENT_KEYS
    ]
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
        problems.append(
            f"'experiment.description': expected at most {MAX_DESCRIPTION} characters, got "
            f"{len(description)} (notes longer than that belong in a file next to the experiment)"
        )
    return problems


def document_problems(document, source: str) -> tuple[dict, list[str]]:
    """Every problem of a parsed document's sections and ``[experiment]`` header, and a document to check
    the rest with (so that one round reports everything): unknown sections and sections that are no table
    left out, a bad or missing name, scene, seed or description replaced by a stand-in.

    ConfigError at once only for what leaves nothing to check: not a table, or nested too deeply.
    """
    if not isinstance(document, dict):
        raise ConfigError([f"expected a TOML document (a table), got {type(document).__name__}"], source)
    if problem := depth_problem(document):
        raise ConfigError([problem], source)
    problems = _section_problems(document)
    header = document.get("experiment")
    if isinstance(header, dict):
        problems += _header_problems(header)
    usable = {key: value for key, value in document.items() if key in SECTIONS and isinstance(value, dict)}
    usable["experiment"] = _usable_header(header if isinstance(header, dict) else {})
    return usable, problems


def _usable_header(header: dict) -> dict:
    """``header`` with its known keys only, and a stand-in for each bad value (its problem is reported)."""
    usable = {key: header[key] for key in EXPERIMENT_KEYS if key in header}
    if "name" not in usable or _name_problem(usable["name"]):
        usable["name"] = "experiment"
    if "scene" not in usable or _scene_problem(usable["scene"]):
        usable["scene"] = scene_names()[0]
    seed = usable.get("seed", 0)
    if type(seed) is not int or not 0 <= seed < SEED_LIMIT:
        usable.pop("seed", None)
    if not isinstance(usable.get("description", ""), str):
        usable.pop("description")
    return usable


def check_document(document, source: str) -> dict:
    """The ``[experiment]`` header of a parsed document whose sections and header are valid; ConfigError otherwise."""
    usable, problems = document_problems(document, source)
    if problems:
        raise ConfigError(problems, source)
    return cast(dict, usable["experiment"])  # no problems: the header is the file's own
