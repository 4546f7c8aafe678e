"""The package's layout: modules of at most 400 lines, or a reason at the top of the module that says why;
the layout page and the README's Layout section name what is in the tree."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "angio_sweep"
MAX_LINES = 400
REASON = "Over 400 lines:"
# long for a reason given here rather than in their docstrings, which change with their kernels
LONG_BY_DESIGN: dict[str, str] = {}


def _modules() -> dict[str, Path]:
    return {path.relative_to(PACKAGE).as_posix(): path for path in sorted(PACKAGE.rglob("*.py"))}


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


def test_every_module_over_400_lines_says_why_at_its_top():
    unexplained = []
    for name, path in _modules().items():
        if _lines(path) <= MAX_LINES or name in LONG_BY_DESIGN:
            continue
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        if not any(line.startswith(REASON) for line in doc.splitlines()):
            unexplained.append(f"{name} ({_lines(path)} lines)")
    assert not unexplained, (
        f"modules over {MAX_LINES} lines without a line '{REASON} ...' in their docstring "
        f"(split them by concept, or say why not): {', '.join(unexplained)}"
    )


def test_a_stated_reason_belongs_to_a_module_that_needs_one():
    """A reason outlives the length it explained: a module back under the limit drops it (and its list entry)."""
    modules = _modules()
    stale = [name for name in LONG_BY_DESIGN if name not in modules or _lines(modules[name]) <= MAX_LINES]
    for name, path in modules.items():
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        if _lines(path) <= MAX_LINES and any(line.startswith(REASON) for line in doc.splitlines()):
            stale.append(name)
    assert not stale, f"a reason for a length these modules no longer have: {', '.join(stale)}"


LAYOUT = ROOT / "docs" / "explanation" / "layout.md"
LISTED = ("model", "config", "simulation", "sweep", "analysis")  # a line per module in the layout page


@pytest.mark.parametrize("package", LISTED)
def test_the_layout_page_names_every_module(package):
    text = LAYOUT.read_text()
    modules = [p.stem for p in (PACKAGE / package).glob("*.py") if p.stem != "__init__"]
    missing = [m for m in modules if f"{m}.py" not in text]
    assert not missing, f"docs/explanation/layout.md does not name {package}/{missing}"


def test_the_layout_page_names_every_benchmark_and_the_readme_every_layer():
    text = LAYOUT.read_text()
    modules = [p.stem for p in (PACKAGE / "bench").glob("*.py") if not p.stem.startswith("__")]
    missing = [m for m in modules if f"bench.{m}" not in text and f"--{m.replace('_', '-')}" not in text]
    assert not missing, f"docs/explanation/layout.md does not name bench.{missing}"
    readme = (ROOT / "README.md").read_text()
    layout = readme[readme.index("## Layout") :]
    layers = [p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").is_file()]
    assert not [n for n in layers if f"`{n}/`" not in layout], "README's Layout section names every layer"
    assert "scripts/" in layout and "docs/explanation/layout.md" in layout
