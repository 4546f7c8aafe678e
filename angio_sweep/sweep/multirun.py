"""Command-line axes (Hydra-style multirun): ``--sweep params.mu=1,10,100 --sweep params.M=0,1``.

Each ``--sweep KEY=V1,V2,...`` adds one axis to the file's ``[sweep]`` (made
if the file has none) before validation, so it is checked exactly like an
axis written in the file: an unknown key gets a "did you mean", a bad value
is reported with the runs it occurs in, and each problem names the
``--sweep`` it comes from. The values are TOML values separated by commas
outside brackets and quotes (``--sweep 'grid.shape=[32,32],[64,64]'``); the
axis is named by the key's last part (``mu``), and its labels are the values
(numbers, strings) or the text given for each (lists, tables).

A key the file already sweeps is refused (replace its values with
``--set 'sweep.axes[i].values=[...]'``), as is a key also given with ``--set``.
The axes are part of the experiment like ``--set``: they are recorded in every
result (attribute ``command_line_axes``) and in the folder's ``sweep.json``, and
``results_folder`` gives the invocation its own folder.
"""

from __future__ import annotations

import copy
import re

from ..config.errors import ConfigError
from ..config.overrides import override_arg, parse_value
from .plan import _DIM_NAME, RESERVED_NAMES

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*(\.[A-Za-z_][A-Za-z0-9_-]*)*")
_OPEN, _CLOSE = "[{", "]}"


class CommandLineAxis:
    """One ``--sweep KEY=V1,V2,...``: its key, its values, the texts they were given as, and the item itself."""

    def __init__(self, item: str, key: str, values: list, texts: list[str]):
        self.item, self.key, self.values, self.texts = item, key, values, texts

    @property
    def arg(self) -> str:
        """How a message names it: ``--sweep params.mu=1,10,100``."""
        return f"--sweep {self.item}"

    def axis_table(self, name: str) -> dict:
        """The ``[[sweep.axes]]`` table it adds to the document."""
        table: dict = {"name": name, "key": self.key, "values": list(self.values)}
        if not all(isinstance(v, (int, float, str)) and not isinstance(v, bool) for v in self.values):
            table["labels"] = list(self.texts)  # lists, tables, booleans: labelled by the text given
        return table


def split_values(text: str) -> list[str]:
    """``1,10,100`` -> ['1', '10', '100']; commas inside brackets, braces or quotes do not split."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in _OPEN:
            depth += 1
        elif ch in _CLOSE:
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def parse_sweeps(items) -> tuple[list[CommandLineAxis], list[str]]:
    """``["params.mu=1,10,100", ...]`` -> the command-line axes that parse, and a problem naming each bad
    ``--sweep``."""
    out, problems = [], []
    for item in items or ():
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not _KEY.fullmatch(key):
            problems.append(f"--sweep {item}: expected KEY=V1,V2,... with KEY a dotted path such as params.mu")
            continue
        texts = split_values(text)
        if any(not t for t in texts):
            problems.append(f"--sweep {item}: expected values separated by commas, e.g. params.mu=1,10,100")
            continue
        values, bad = [], []
        for t in texts:
            try:
                values.append(parse_value(t))
            except ValueError:
                bad.append(t)
        if bad:
            problems.append(
                f"--sweep {item}: {', '.join(map(repr, bad))} is not a TOML value; expected values such as "
                f'1, 1e-3, true, [32, 32] or "linear", separated by commas'
            )
            continue
        out.append(CommandLineAxis(item.strip(), key, values, texts))
    seen: dict[str, CommandLineAxis] = {}
    for axis in out:
        if axis.key in seen:
            problems.append(f"{axis.arg}: '{axis.key}' is also swept by {seen[axis.key].arg}; give it once")
        seen.setdefault(axis.key, axis)
    return list(seen.values()), problems


def _axis_name(key: str, taken: set[str]) -> str:
    """The key's last part (``params.mu`` -> ``mu``), else the whole key with '_' (``params_mu``)."""
    for name in (key.rsplit(".", 1)[-1], key.replace(".", "_").replace("-", "_")):
        if _DIM_NAME.fullmatch(name) and name not in taken and name not in RESERVED_NAMES:
            return name
    return key.replace(".", "_").replace("-", "_") + "_axis"


def add_axes(
    document: dict, axes: list[CommandLineAxis], swept, overrides, file_name: str
) -> tuple[dict, list[CommandLineAxis], int, list[str]]:
    """A copy of ``document`` with the command-line axes that can be added appended to ``[sweep]``, those axes,
    how many axes the file had, and a problem naming the ``--sweep`` of each that cannot.

    ``swept``: (key, what sweeps it, how to change that) for the file's own swept keys (``experiment._swept``);
    ``overrides``: the --set (key, value) pairs.
    """
    problems: list[str] = []
    for kind in ("study", "explore"):
        if kind in document:
            problems.append(
                f"{axes[0].arg}: {file_name} has a [{kind}] section, which sets its own runs; --sweep adds axes "
                f"to a [sweep] (or to a file with no design)"
            )
    section = document.get("sweep")
    if isinstance(section, dict) and "design" in section:
        problems.append(
            f"{axes[0].arg}: the sweep of {file_name} is a {section['design']} design, whose points are samples; "
            f"--sweep adds an axis to a product of axes ([[sweep.axes]])"
        )
    if problems:
        return document, [], 0, problems
    added = []
    for axis in axes:
        before = len(problems)
        for key, by, change in swept:
            if _overlap(axis.key, key):
                part = "" if axis.key == key else f" (part of '{min(axis.key, key, key=len)}')"
                problems.append(
                    f"{axis.arg}: '{axis.key}'{part} is already {by} in {file_name}; to replace that axis's "
                    f"values, use {change} instead, or edit {file_name}"
                )
        for key, value in overrides:
            if _overlap(axis.key, key):
                problems.append(
                    f"{axis.arg}: '{key}' is also set by {override_arg(key, value)}; every run of the axis would "
                    f"replace it: give one of them"
                )
        if len(problems) == before:
            added.append(axis)
    document = copy.deepcopy(document)
    section = document.setdefault("sweep", {})
    if not isinstance(section, dict):
        return document, [], 0, problems  # the file's own error ('sweep' must be a table) is the parser's
    existing = section.setdefault("axes", [])
    if not isinstance(existing, list):
        return document, [], 0, problems
    n_file = len(existing)
    taken = {a.get("name") for a in existing if isinstance(a, dict)}
    for axis in added:
        name = _axis_name(axis.key, taken)
        taken.add(name)
        existing.append(axis.axis_table(name))
    return document, added, n_file, problems


def _overlap(a: str, b: str) -> bool:
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def blame_axes(err: ConfigError, axes: list[CommandLineAxis], n_file: int) -> ConfigError:
    """``err`` with each problem of a command-line axis (at ``sweep.axes[k]`` or at its key) naming its --sweep."""
    problems = []
    for problem in err.problems:
        for k, axis in enumerate(axes, n_file):
            where = f"sweep.axes[{k}]"
            if "the file's own value" in problem and where in problem:  # the file's value at a --sweep key
                problem = re.sub(rf"axis '[^']*' \({re.escape(where)}: [^)]*\)", axis.arg, problem)
                break
            if where in problem:
                problem = problem.replace(f"'{where}.key': ", "")
                problem = re.sub(rf"'?{re.escape(where)}\.values\[(\d+)\]'?", _value_number, problem)
                problem = re.sub(r"\(also values\[(\d+)\]\)", lambda m: f"(also {_value_number(m)})", problem)
                problem = f"{axis.arg}: {problem.replace(where + '.', '').replace(where, 'the axis')}"
                break
            if re.search(rf"'{re.escape(axis.key)}(\.[^']*)?'", problem):
                problem = f"{axis.arg}: {problem}"
                break
        problems.append(problem)
    return ConfigError(problems, err.source)


def _value_number(match: re.Match) -> str:
    return f"value {int(match.group(1)) + 1}"


def axes_text(axes) -> str:
    """What results record: one ``KEY=V1,V2,...`` per axis, joined by '; '."""
    return "; ".join(axis.item if isinstance(axis, CommandLineAxis) else str(axis) for axis in axes)
