"""Command-line overrides of an experiment file: ``--set params.mu=100 --set grid.shape=[128,128]``.

Each override is ``KEY=VALUE`` (Hydra style): KEY a dotted path into the
file's document (``params.mu``, ``experiment.seed``, ``time.t_end``; an item of
a list by its index from 0: ``sweep.axes[0].values`` replaces an axis's values), VALUE a
TOML value (``100``, ``1e-3``, ``true``, ``[128, 128]``, ``"linear"``; a bare
word such as ``linear`` is taken as a string). They are applied to the parsed
document before it is validated, so they are checked exactly like the file,
and a problem at an overridden key is reported as ``--set KEY=VALUE: ...``.
The overridden experiment is another configuration: its runs get new ids, and
each result records the overrides (attribute ``overrides``).
"""

from __future__ import annotations

import copy
import json
import re
import tomllib

from ..model.params import PARAMS
from .errors import ConfigError

_PART = r"[A-Za-z_][A-Za-z0-9_-]*(\[[0-9]+\])?"  # a name, or an item of a list: axes[0]
_KEY = re.compile(rf"{_PART}(\.{_PART})*")
_BARE_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.+-]*")


def parse_value(text: str):
    """A TOML value from its text (a bare word is a string); ValueError if it is neither."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError as err:
        if _BARE_WORD.fullmatch(text.strip()) and text.strip() not in ("true", "false", "inf", "nan"):
            return text.strip()
        raise ValueError(f"not a TOML value ({err})") from None


def parse_overrides(items) -> list[tuple[str, object]]:
    """``["params.mu=100", ...]`` -> ``[("params.mu", 100), ...]``; ConfigError naming each bad one."""
    out, problems = override_pairs(items)
    if problems:
        raise ConfigError(problems, "command line")
    return out


def override_pairs(items) -> tuple[list[tuple[str, object]], list[str]]:
    """The (key, value) pairs of the ``--set`` items that parse, and a problem naming each that does not."""
    out, problems = [], []
    for item in items or ():
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not _KEY.fullmatch(key):
            problems.append(f"--set {item}: expected KEY=VALUE with KEY a dotted path such as params.mu")
            continue
        try:
            out.append((key, parse_value(text)))
        except ValueError as err:
            problems.append(
                f'--set {key}: {err}; expected a TOML value such as 100, 1e-3, true, [128, 128] or "linear"'
            )
    return out, problems


def _section_hint(parts: list[str]) -> str:
    """' (did you mean ...?)': the section that has this key (``mu`` -> ``params.mu``), else a close section name."""
    # deferred, start-up: loads pydantic (importing this module alone does not)
    from .messages import did_you_mean

    if len(parts) == 1 and parts[0] in PARAMS:
        return f" (did you mean 'params.{parts[0]}'?)"
    if len(parts) == 1:
        return did_you_mean(parts[0], PARAMS, "'params.{}'")
    # deferred, start-up: loads pydantic (importing this module alone does not)
    from .schema import CONFIG_SECTIONS

    return did_you_mean(parts[0], CONFIG_SECTIONS)


def apply_overrides(document: dict, overrides, sections) -> dict:
    """A copy of ``document`` with each (key, value) set; the first key part must be one of ``sections``."""
    document, problems = overridden(document, overrides, sections)
    if problems:
        raise ConfigError(problems, "command line")
    return document


def overridden(document: dict, overrides, sections) -> tuple[dict, list[str]]:
    """A copy of ``document`` with each (key, value) that can be set, and a problem naming each that cannot."""
    document = copy.deepcopy(document)
    problems = []
    for key, value in overrides:
        parts = key.split(".")
        if parts[0] not in sections:
            problems.append(
                f"--set {key}: unknown section '{parts[0]}'{_section_hint(parts)}; expected one of: "
                f"{', '.join(sections)}"
            )
            continue
        if len(parts) == 1:
            problems.append(f"--set {key}: expected a key inside the section, e.g. {parts[0]}.<key>")
            continue
        if problem := _set(document, parts, value):
            problems.append(f"--set {key}: {problem}")
    return document, problems


def _set(document: dict, parts: list[str], value) -> str | None:
    """Set the value at the path ``parts`` (``axes[0]`` indexes a list), making tables on the way; a problem or None."""
    table = document
    for i, part in enumerate(parts):
        name, _, index = part.rstrip("]").partition("[")
        if not isinstance(table, dict):
            return f"'{'.'.join(parts[:i])}' is not a table in the file"
        last = i == len(parts) - 1
        if not index:
            if last:
                table[name] = value
                return None
            table = table.setdefault(name, {})
            continue
        items = table.get(name)
        if not isinstance(items, list) or int(index) >= len(items):
            where = "'" + ".".join([*parts[:i], name]) + "'"
            if isinstance(items, list):
                return f"{where} has {len(items)} item(s) in the file, [0] to [{len(items) - 1}]; no item [{index}]"
            return f"{where} is not a list in the file, so it has no item [{index}]"
        if last:
            items[int(index)] = value
            return None
        table = items[int(index)]
    return None


def override_text(overrides) -> str:
    """What results record: one ``key = value`` per override, in TOML syntax, joined by '; '."""
    return "; ".join(f"{key} = {_text(value)}" for key, value in overrides)


def override_arg(key: str, value) -> str:
    """How a message names one override: ``--set params.mu=5``."""
    return f"--set {key}={_text(value)}"


def blame(err: ConfigError, overrides, aliases=None) -> ConfigError:
    """``err`` with each problem at an overridden key (below it, or at the section it is in) said to come from
    ``--set``. ``aliases``: {override key: the keys it sets values of}, e.g. ``sweep.axes[0].values`` sets
    ``params.mu`` in every run, so a bad value reported at 'params.mu' names that ``--set``."""
    if not overrides:
        return err
    keys = {key: value for key, value in overrides}
    problems = []
    for problem in err.problems:
        for key in sorted(keys, key=len, reverse=True):
            parts = key.split(".")
            parents = [".".join(parts[:n]) for n in range(1, len(parts))]  # 'stepper.name': a problem at 'stepper'
            if (
                re.search(rf"'{re.escape(key)}([.\[][^']*)?'", problem)
                or problem.startswith(f"{key}:")
                or any(problem.startswith(f"'{p}':") for p in parents)
                or any(re.search(rf"'{re.escape(a)}([.\[][^']*)?'", problem) for a in (aliases or {}).get(key, ()))
            ):
                problem = f"{override_arg(key, keys[key])}: {problem}"
                break
        else:  # a key beside an overridden one (e.g. vegf.slope, needed after --set vegf.kind=linear)
            near = [
                k
                for k in keys
                if "." in k and f"'{k.rsplit('.', 1)[0]}." in problem and "required but missing" in problem
            ]
            if near:
                problem += " (after " + ", ".join(override_arg(k, keys[k]) for k in near) + ")"
        problems.append(problem)
    return ConfigError(problems, err.source)


def _text(value) -> str:
    """A value in TOML syntax (JSON's numbers, strings, booleans and arrays are TOML's too)."""

    try:
        return json.dumps(value, separators=(", ", " = "))
    except (TypeError, ValueError):
        return repr(value)
