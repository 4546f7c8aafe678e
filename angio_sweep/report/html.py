"""The HTML of a report: escaped text, tables, sections and the page around them (no script, no network).

Everything that comes from a results folder (run ids, labels, failure reasons,
attributes) is untrusted text: it enters the page through ``esc`` only. The page
carries a Content-Security-Policy that allows inline styles and ``data:`` images
and nothing else, so that even a mistake in escaping could run no script and
fetch nothing.
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Sequence

import numpy as np

# no script, no fetch: inline styles and images embedded as data: URIs only
POLICY = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"

STYLE = """
body { font: 14px/1.45 system-ui, sans-serif; margin: 0 auto; max-width: 1200px; padding: 0 1.5em 3em; color: #222; }
h1 { font-size: 1.6em; margin-top: 1em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
h3 { margin: 1.2em 0 0.3em; }
nav a { margin-right: 1em; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.92em; }
th, td { border: 1px solid #ddd; padding: 0.2em 0.55em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.failed td { background: #fdecea; } tr.corrupt td, tr.missing td, tr.running td { background: #fff6dd; }
figure { display: inline-block; margin: 0.5em 1em 1em 0; vertical-align: top; }
figure img { max-width: 100%; border: 1px solid #eee; } figcaption { font-size: 0.85em; color: #555; }
pre { background: #f7f7f7; padding: 0.6em; overflow-x: auto; font-size: 0.88em; }
p.note { color: #555; } ul.notes { color: #555; font-size: 0.9em; }
"""


def esc(value) -> str:
    """``value`` as HTML text: every <, >, &, and quote escaped (also safe inside attribute values)."""
    return html.escape(str(value), quote=True)


def number(value) -> str:
    """A number for a table cell: 4 significant digits, '-' for NaN or missing."""
    if value is None:
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return "-" if not math.isfinite(float(value)) else f"{float(value):.4g}"
    return str(value)


def cell(value) -> str:
    """A <td> of a value: numbers right-aligned, everything escaped."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
        return f'<td class="num">{esc(number(value))}</td>'
    return f"<td>{esc(value)}</td>"


def table(head: Sequence[str], rows: Iterable[Sequence], row_classes: Sequence[str] | None = None, ident="") -> str:
    """A table of escaped cells; ``row_classes``: a CSS class per row (e.g. the run's state)."""
    rows = list(rows)
    classes = list(row_classes) if row_classes is not None else [""] * len(rows)
    body = "".join(
        (f'<tr class="{esc(c)}">' if c else "<tr>") + "".join(cell(v) for v in row) + "</tr>\n"
        for row, c in zip(rows, classes)
    )
    ident = f' id="{esc(ident)}"' if ident else ""
    return f"<table{ident}><thead><tr>{''.join(f'<th>{esc(h)}</th>' for h in head)}</tr></thead>\n<tbody>\n{body}</tbody></table>\n"


def key_values(pairs: Iterable[tuple[str, object]], ident="") -> str:
    """A two-column table: key, value."""
    return table(("key", "value"), ([k, v] for k, v in pairs), ident=ident)


def paragraph(text: str, note: bool = False) -> str:
    return f'<p class="note">{esc(text)}</p>\n' if note else f"<p>{esc(text)}</p>\n"


def notes(items: Iterable[str]) -> str:
    items = list(items)
    return '<ul class="notes">' + "".join(f"<li>{esc(i)}</li>" for i in items) + "</ul>\n" if items else ""


def preformatted(text: str) -> str:
    return f"<pre>{esc(text)}</pre>\n"


def details(summary: str, body: str) -> str:
    """A collapsed block: ``body`` is HTML already built of escaped parts."""
    return f"<details><summary>{esc(summary)}</summary>\n{body}</details>\n"


def figure(data_uri: str, caption: str) -> str:
    """An embedded image (``data_uri`` is built by the report from PNG bytes, never from the folder's text)."""
    return (
        f'<figure><img src="{esc(data_uri)}" alt="{esc(caption)}" loading="eager">'
        f"<figcaption>{esc(caption)}</figcaption></figure>\n"
    )


def heading(text: str) -> str:
    return f"<h3>{esc(text)}</h3>\n"


def section(ident: str, title: str, body: str) -> str:
    return f'<section id="{esc(ident)}">\n<h2>{esc(title)}</h2>\n{body}</section>\n'


def page(title: str, subtitle: str, sections: Sequence[tuple[str, str, str]]) -> str:
    """The whole document: a title, a table of contents, then (ident, title, body HTML) per section."""
    nav = "".join(f'<a href="#{esc(i)}">{esc(t)}</a>' for i, t, _ in sections)
    body = "".join(section(i, t, b) for i, t, b in sections)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f'<meta http-equiv="Content-Security-Policy" content="{esc(POLICY)}">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{esc(title)}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n"
        f'<h1>{esc(title)}</h1>\n<p class="note">{esc(subtitle)}</p>\n<nav>{nav}</nav>\n{body}</body>\n</html>\n'
    )
