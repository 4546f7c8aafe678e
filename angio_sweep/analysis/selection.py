"""``--sel DIM=LABEL``: one label of a dimension, chosen before a reduction (``ensemble``, ``sensitivity``, ``plot``).

A label is matched against the dimension's coordinate as its type says: a
number within a relative 1e-9 (``--sel mu=10`` finds 10.0), a string exactly
(``--sel vegf=tumour``). A sweep dimension may also be named by the
configuration key its axis sets (``--sel params.mu=10``). Every problem names
the ``--sel``, with a "did you mean" for a misspelt dimension or label, and
the labels there are.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..config.errors import did_you_mean


def parse_selections(items: Sequence[str] | None) -> list[tuple[str, str]]:
    """``["mu=10", "vegf=tumour"]`` -> [("mu", "10"), ("vegf", "tumour")]; ValueError naming a bad one."""
    out = []
    for item in items or ():
        dim, sep, label = item.partition("=")
        if not sep or not dim.strip() or not label.strip():
            raise ValueError(f"--sel {item}: expected DIM=LABEL, e.g. --sel mu=10 or --sel vegf=tumour")
        out.append((dim.strip(), label.strip()))
    dims = [d for d, _ in out]
    twice = sorted({d for d in dims if dims.count(d) > 1})
    if twice:
        raise ValueError(f"--sel {twice[0]}=...: given more than once; select one label of each dimension")
    return out


def labels_text(values) -> str:
    values = list(values)
    shown = ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in values[:12])
    return shown + (f", ... ({len(values)} labels)" if len(values) > 12 else "")


def match_label(dim: str, label: str, values) -> object:
    """The coordinate value of ``dim`` that ``label`` names; ValueError naming the --sel and the labels."""
    values = list(np.asarray(values).tolist())
    numeric = values and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    if numeric:
        try:
            x = float(label)
        except ValueError:
            x = None
        if x is not None:
            for v in values:
                if np.isclose(float(v), x, rtol=1e-9, atol=0.0) or float(v) == x:
                    return v
    else:
        for v in values:
            if str(v) == label:
                return v
    hint = did_you_mean(label, [str(v) for v in values])
    raise ValueError(f"--sel {dim}={label}: no label {label!r} on '{dim}'{hint}; its labels: {labels_text(values)}")


def resolve(selections, coords: Mapping[str, Sequence], keys: Mapping[str, Sequence[str]] | None = None) -> dict:
    """{dim: coordinate value} for each (dim or configuration key, label); ValueError naming the first bad --sel.

    ``coords``: the labels of each dimension that may be selected; ``keys``: the configuration keys each
    dimension's axis sets (``{"mu": ("params.mu",)}``), so that ``params.mu=10`` names ``mu``.
    """
    out = {}
    for name, label in selections:
        dim = name
        if dim not in coords and keys:
            dim = next((d for d, ks in keys.items() if name in ks), name)
        if dim not in coords:
            choices = list(coords) + [k for ks in (keys or {}).values() for k in ks]
            raise ValueError(
                f"--sel {name}={label}: no dimension '{name}'{did_you_mean(name, choices)}; "
                f"expected one of: {', '.join(coords) or 'none (nothing to select)'}"
            )
        out[dim] = match_label(name, label, coords[dim])
    return out


def left_dims_text(dims: Sequence[str], coords: Mapping[str, Sequence]) -> str:
    """``--sel M=0 --sel vegf=linear (labels: M: 0, 1; vegf: linear, tumour)``: how to select each of ``dims``."""
    example = " ".join(f"--sel {d}={_first(coords[d])}" for d in dims)
    labels = "; ".join(f"{d}: {labels_text(np.asarray(coords[d]).tolist())}" for d in dims)
    return f"{example} (labels: {labels})"


def _first(values) -> str:
    v = np.asarray(values).tolist()[0]
    return f"{v:g}" if isinstance(v, float) else str(v)
