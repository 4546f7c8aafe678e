"""Reference tables generated from the code: the experiment-file keys and the parameter table.

Two directives, so that the reference can never drift from the schema:

``.. angio-config-keys::``
    one table per section of a run's configuration, walked from the pydantic
    model ``RunConfig.model_fields`` (key, type, default, allowed values or
    range, unit, description); a section that is a union of models told apart
    by a discriminator (``vegf.kind``, ``stepper.name``) gets one table per kind.
``.. angio-study-keys::``
    the ``[study]`` section's keys, walked the same way from its schema
    (``StudySection``: its own keys, ``[study.reference]``, ``[[study.method]]``,
    ``[study.map]``, ``[study.charts]``).
``.. angio-params::``
    the model parameters from ``PARAMS`` (default, unit, valid range, default
    sampling range, source, meaning).

The only imports of the package are the lines below: when modules move,
only they change.
"""

from __future__ import annotations

import copy
import math
import types
import typing
from typing import Any, Literal, Union, get_args, get_origin

from docutils import nodes
from docutils.parsers.rst import Parser
from docutils.utils import new_document
from pydantic import BaseModel
from pydantic_core import PydanticUndefined
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

from angio_sweep import RunConfig  # the schema of one run (public: angio_sweep.config.schema.RunConfig)
from angio_sweep.config.study import StudySection  # the schema of a [study] section
from angio_sweep.model.params import PARAMS  # the parameter declarations

logger = logging.getLogger(__name__)

# Units of the keys that carry a model dimension (the parameters' own come from PARAMS). A field may
# also declare one itself: Field(..., json_schema_extra={"unit": ...}) takes precedence.
UNITS = {
    "grid.domain": "length unit",
    "time.t_end": "time unit",
    "time.dt": "time unit",
    "noise.dt_ref": "time unit",
    "noise.dt_path": "time unit",
    "output.field_interval": "time unit",
    "output.cell_interval": "time unit",
    "cells.position_mean": "length unit",
    "cells.position_std": "length unit",
    "cells.positions": "length unit",
    "cells.x_floor": "length unit",
    "vegf.centre": "length unit",
    "vegf.rate": "1/length unit^2",
}


def _type_text(annotation: Any) -> str:
    """A TOML-reader's name for a Python annotation: number, integer, list of ..., one of ..."""
    origin, args = get_origin(annotation), get_args(annotation)
    if annotation is float:
        return "number"
    if annotation is int:
        return "integer"
    if annotation is bool:
        return "boolean"
    if annotation is str:
        return "string"
    if annotation is type(None):
        return "none"
    if annotation is Any:
        return "value"
    if annotation is dict or origin is dict:
        return "table"
    if origin is Literal:
        return "one of " + ", ".join(f'``"{a}"``' if isinstance(a, str) else f"``{a}``" for a in args)
    if origin in (list, tuple):
        inner = [a for a in args if a is not Ellipsis]
        return "list of " + (_type_text(inner[0]) if inner else "values")
    if origin in (Union, types.UnionType):
        parts = [_type_text(a) for a in args if a is not type(None)]
        text = " or ".join(parts)
        return text + (" (optional)" if type(None) in args else "")
    if origin is typing.Annotated:
        return _type_text(args[0])
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "table"
    return str(annotation).replace("typing.", "")


def _constraints(field) -> str:
    """The range a field's metadata (gt, ge, lt, le, lengths) allows, as text."""
    words = {"gt": ">", "ge": ">=", "lt": "<", "le": "<=", "min_length": "length >=", "max_length": "length <="}
    parts = []
    for item in field.metadata:
        for attr, word in words.items():
            value = getattr(item, attr, None)
            if value is not None:
                parts.append(f"{word} {value:g}" if isinstance(value, float) else f"{word} {value}")
    return ", ".join(parts)


def _default_text(field, required: str = "from the scene") -> str:
    if field.default_factory is not None:
        try:
            value = field.default_factory()
        except TypeError:
            return "(computed)"
        if isinstance(value, BaseModel):
            return "(its keys' defaults)"
    elif field.default is PydanticUndefined:
        return required
    else:
        value = field.default
    if isinstance(value, str):
        return f'``"{value}"``'
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return f"``{value!r}``".replace("None", "none") if value is not None else "none"


def _cell(text: str) -> str:
    """Text for a table cell: on one line, with reStructuredText's markup characters escaped."""
    text = " ".join(str(text).split())
    if "``" not in text:
        text = text.replace("\\", "\\\\").replace("*", "\\*").replace("`", "\\`").replace("|", "\\|")
    return text or " "


def _models_of(annotation) -> list[type[BaseModel]]:
    """The model(s) of a section: one, or the members of a discriminated union."""
    if get_origin(annotation) is typing.Annotated:
        annotation = get_args(annotation)[0]
    if get_origin(annotation) in (Union, types.UnionType):
        return [a for a in get_args(annotation) if isinstance(a, type) and issubclass(a, BaseModel)]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return []


def _discriminator(model: type[BaseModel]) -> tuple[str, str] | None:
    for name, field in model.model_fields.items():
        if get_origin(field.annotation) is Literal and len(get_args(field.annotation)) == 1:
            return name, get_args(field.annotation)[0]
    return None


def _unit(key: str, field) -> str:
    extra = field.json_schema_extra if isinstance(field.json_schema_extra, dict) else {}
    if "unit" in extra:
        return str(extra["unit"])
    section, _, name = key.partition(".")
    if section == "params" and name in PARAMS:
        return PARAMS[name].unit
    return UNITS.get(key, "")


def _range(key: str, field) -> str:
    section, _, name = key.partition(".")
    if section == "params" and name in PARAMS:
        return PARAMS[name].range_text()
    return _constraints(field)


def _table(title: str, section: str, model, skip: str | None = None, required: str = "from the scene") -> list[str]:
    lines = [
        f".. list-table:: {title}",
        "   :header-rows: 1",
        "   :widths: 18 16 12 14 10 30",
        "",
        "   * - key",
        "     - type",
        "     - default",
        "     - range",
        "     - unit",
        "     - meaning",
    ]
    for name, field in model.model_fields.items():
        key = f"{section}.{name}" if section else name
        if name == skip:
            continue
        meaning = field.description or ""
        lines += [
            f"   * - ``{key}``",
            f"     - {_cell(_type_text(field.annotation))}",
            f"     - {_cell(_default_text(field, required))}",
            f"     - {_cell(_range(key, field))}",
            f"     - {_cell(_unit(key, field))}",
            f"     - {_cell(meaning)}",
        ]
    return lines + [""]


def config_key_lines() -> list[str]:
    """The reStructuredText of every section's key table, walked from RunConfig."""
    lines: list[str] = []
    for name, field in RunConfig.model_fields.items():
        models = _models_of(field.annotation)
        if not models:
            continue
        lines += [f"``[{name}]``", "-" * (len(name) + 6), ""]
        if (doc := (models[0].__doc__ or "").strip()) and len(models) == 1:
            lines += [doc.split("\n\n")[0], ""]
        for model in models:
            tag = _discriminator(model) if len(models) > 1 else None
            if tag:
                title = f'``{name}.{tag[0]} = "{tag[1]}"``'
                lines += _table(title, name, model, skip=None)
            else:
                lines += _table(f"``[{name}]``", name, model)
    return lines


def _nested_model(annotation) -> tuple[type[BaseModel] | None, bool]:
    """The model a field holds (directly, optionally, or as a list of them) and whether it is a list."""
    for candidate in [annotation, *get_args(annotation)]:
        if isinstance(candidate, type) and issubclass(candidate, BaseModel):
            return candidate, False
        if get_origin(candidate) is list:
            inner = get_args(candidate)[0]
            if isinstance(inner, type) and issubclass(inner, BaseModel):
                return inner, True
    return None, False


def study_key_lines() -> list[str]:
    """One table for ``[study]``'s own keys, then one per sub-table, walked from StudySection."""
    own = type("StudyKeys", (), {})
    own.model_fields = {n: f for n, f in StudySection.model_fields.items() if _nested_model(f.annotation)[0] is None}
    lines = _table("``[study]``", "study", own, required="required")
    for name, field in StudySection.model_fields.items():
        model, many = _nested_model(field.annotation)
        if model is None:
            continue
        table = f"[[study.{name}]]" if many else f"[study.{name}]"
        doc = (model.__doc__ or "").strip().split("\n\n")[0]
        lines += [f"``{table}``: {doc}" if doc else f"``{table}``", ""]
        lines += _table(f"``{table}``", f"study.{name}", model, required="required")
    return lines


def params_lines() -> list[str]:
    lines = [
        ".. list-table:: Model parameters (``[params]``)",
        "   :header-rows: 1",
        "   :widths: 12 10 14 14 14 10 30",
        "",
        "   * - name",
        "     - default",
        "     - unit",
        "     - valid range",
        "     - sampling range",
        "     - source",
        "     - meaning",
    ]
    for p in PARAMS.values():
        sampling = p.sample_range
        sampling_text = f"[{sampling[0]:g}, {sampling[1]:g}]" if sampling else "none (default 0)"
        lines += [
            f"   * - ``{p.name}``",
            f"     - {p.default:g}",
            f"     - {_cell(p.unit)}",
            f"     - {_cell(p.range_text())}",
            f"     - {sampling_text}",
            f"     - {_cell(p.source)}",
            f"     - {_cell(p.description)}",
        ]
    return lines + [""]


class _Generated(SphinxDirective):
    has_content = False

    def lines(self) -> list[str]:
        raise NotImplementedError

    def run(self) -> list[nodes.Node]:
        # parsed as reStructuredText whatever the page's own markup (a MyST page would read it as Markdown)
        # and its problems are reported as Sphinx warnings (so that -W fails on them), not on stderr
        settings = copy.copy(self.state.document.settings)
        settings.report_level = 5
        document = new_document(f"<{self.name}>", settings)
        Parser().parse("\n".join(self.lines()), document)
        for message in list(document.findall(nodes.system_message)):
            if message["level"] >= 2:
                logger.warning("generated reference: %s", message.astext(), location=self.get_location())
            message.parent.remove(message)
        return document.children


class ConfigKeys(_Generated):
    def lines(self) -> list[str]:
        return config_key_lines()


class StudyKeys(_Generated):
    def lines(self) -> list[str]:
        return study_key_lines()


class Params(_Generated):
    def lines(self) -> list[str]:
        return params_lines()


def setup(app):
    app.add_directive("angio-config-keys", ConfigKeys)
    app.add_directive("angio-study-keys", StudyKeys)
    app.add_directive("angio-params", Params)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
