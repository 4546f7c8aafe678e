"""Validation errors translated into messages a user can act on: the file, the key path, what was expected.

``format_validation_error`` turns pydantic's errors on any schema model into
lines such as ``'params.mu': expected a value >= 0, got -1.0`` (with "did you
mean" for misspelt keys); ``located`` problems raised by the schema's own
cross-field checks are reported at their keys. ``ConfigError`` carries them,
with the source, to the command line (exit 2, one message, no traceback).
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails

from .errors import ConfigError, did_you_mean
from .schema import VEGF_KINDS, RunConfig
from .steppers import STEPPER_NAMES

_UNION_TAGS = {"kind": ("vegf", VEGF_KINDS), "name": ("stepper", STEPPER_NAMES)}
_TYPE_WORDS = {
    "dict_type": "a table",
    "model_type": "a table",
    "model_attributes_type": "a table",
    "list_type": "a list",
    "float_type": "a number",
    "int_type": "an integer",
    "bool_type": "true or false",
    "string_type": "a string",
}


_BOUNDS = {
    "greater_than": (">", "gt"),
    "greater_than_equal": (">=", "ge"),
    "less_than": ("<", "lt"),
    "less_than_equal": ("<=", "le"),
}


def model_members(annotation) -> list[type[BaseModel]]:
    """The BaseModel classes an annotation allows (through Optional, Union, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    out = []
    for a in getattr(annotation, "__args__", ()) or ():
        out.extend(model_members(a))
    return out


def _list_item(annotation):
    """The item annotation of a list[...] (possibly inside Optional), or None."""
    for a in (annotation, *(getattr(annotation, "__args__", ()) or ())):
        if getattr(a, "__origin__", None) is list:
            return a.__args__[0]
    return None


def _tag(model) -> str | None:
    """The discriminator value of a union member (VEGF ``kind``, stepper ``name``)."""
    for key in _UNION_TAGS:
        field = model.model_fields.get(key)
        if field is not None:
            return field.default
    return None


def _walk(model: type[BaseModel], loc: tuple) -> tuple[list, type[BaseModel] | None]:
    """The user's key path of a pydantic location, and the model its last key belongs to.

    Discriminated unions put the member's tag into the location
    (``stepper.semi-implicit.cg_tol``); the user wrote ``stepper.cg_tol``, so tags are dropped.
    """
    path: list = []
    current: Any = model
    owner = None
    for part in loc:
        members = model_members(current)
        if isinstance(part, int):
            path.append(part)
            current = _list_item(current)
            continue
        if len(members) > 1:
            tagged = [m for m in members if _tag(m) == part]
            if tagged:
                current = tagged[0]
                continue
        owner = members[0] if len(members) == 1 else None
        path.append(part)
        fields = getattr(owner, "model_fields", {}) if owner is not None else {}
        current = fields[part].annotation if part in fields else None
    return path, owner


def _path_text(path: list) -> str:
    return ".".join(str(p) if not isinstance(p, int) else f"[{p}]" for p in path).replace(".[", "[")


def _join(base: str, relative: str) -> str:
    if not base:
        return relative
    return base + relative if relative.startswith("[") else f"{base}.{relative}"


def _got(value) -> str:
    return f", got {value!r}"


def _expectation(e: ErrorDetails) -> str:
    """pydantic's message as 'expected ...' (without the input)."""
    message = e["msg"].removeprefix("Value error, ")
    if e["type"] in _TYPE_WORDS:
        return f"expected {_TYPE_WORDS[e['type']]}"
    if e["type"] == "literal_error":
        return "expected " + message.removeprefix("Input should be ")
    if e["type"] in _BOUNDS:
        op, key = _BOUNDS[e["type"]]
        return f"expected a value {op} {e.get('ctx', {}).get(key)}"
    if e["type"] in ("too_short", "too_long"):
        ctx = e.get("ctx", {})
        bound = "at least" if e["type"] == "too_short" else "at most"
        limit = ctx.get("min_length" if e["type"] == "too_short" else "max_length")
        return f"expected {bound} {limit} entr{'y' if limit == 1 else 'ies'}, got {ctx.get('actual_length')}"
    for prefix in ("Input should be ", "Value should be "):
        if message.startswith(prefix):
            return "expected " + message.removeprefix(prefix)
    return message


def _tag_problem(e: ErrorDetails, path: str) -> str:
    """An unknown or missing ``vegf.kind`` / ``stepper.name``."""
    key = e.get("ctx", {}).get("discriminator", "'kind'").strip("'")
    section, choices = _UNION_TAGS.get(key, ("", ()))
    where = _join(path, key)
    if e["type"] == "union_tag_not_found":
        return f"'{where}' is required but missing; expected one of: {', '.join(choices)}"
    tag = e.get("ctx", {}).get("tag", "")
    text = f"'{where}': unknown {key} {tag!r}" + did_you_mean(tag, choices)
    return text + f"; expected one of: {', '.join(choices)}"


def _one_problem(e: ErrorDetails, model: type[BaseModel]) -> list[str]:
    loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-")))
    path_list, owner = _walk(model, loc)
    path = _path_text(path_list)
    if e["type"] == "extra_forbidden":
        allowed = list(getattr(owner, "model_fields", {}))
        msg = f"unknown key '{path}'" + did_you_mean(path_list[-1], allowed)
        return [msg + (f"; allowed keys here: {', '.join(sorted(allowed))}" if allowed else "")]
    if e["type"] == "missing":
        return [f"'{path}' is required but missing"]
    if e["type"] in ("union_tag_invalid", "union_tag_not_found"):
        return [_tag_problem(e, path)]
    message = e["msg"].removeprefix("Value error, ")
    if message.startswith("@"):  # problems located below this model by ``located``
        out = []
        for line in message.splitlines():
            rel, _, text = line[1:].partition("\t")
            out.append(f"'{_join(path, rel)}': {text}")
        return out
    expectation = _expectation(e)
    got = (
        ""
        if ", got " in expectation or (isinstance(e.get("input"), dict) and e["type"] != "model_type")
        else _got(e.get("input"))
    )
    return [f"'{path}': {expectation}{got}" if path else f"{expectation}{got}"]


def format_validation_error(err: ValidationError, model: type[BaseModel] = RunConfig) -> list[str]:
    """One readable line per problem: ``'key.path': expected ..., got ...`` and a suggestion where one helps."""
    problems = []
    for e in err.errors():
        for problem in _one_problem(e, model):
            if problem not in problems:
                problems.append(problem)
    return problems


def validate_run_config(data: dict, source: str | None = None) -> RunConfig:
    """Build a RunConfig from plain data, raising ConfigError with readable problems."""
    try:
        return RunConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_validation_error(err), source) from None
