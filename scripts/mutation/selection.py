"""Coverage-guided test selection: each mutant runs only the focused tests that execute its statement.

Once per module and start, the module's focused tests run under coverage.py with one context per test
(``tests/x.py::test_y[1]``; its fixtures' setup apart, as ``setup:`` + the node id). A mutant then runs:

* no test, when no focused test executes its statement: it survives without running anything;
* every focused test, when the statement runs at import (a ``def`` line and its defaults, a module or
  class constant: every test sees it) or inside a compiled kernel (coverage cannot see numba's code);
* otherwise the tests that execute it, plus every test of a file whose fixture setup executes it (a module-
  or session-scoped fixture is set up by the first test that needs it, on behalf of all that follow).

The tests run fastest first (their durations in the coverage pass), with ``-x``: a mutant dies at the
first failure. Only the tests' own processes are seen: a line run only by a subprocess a test starts
counts as not executed (a survivor, never a false kill; ``--recheck`` runs survivors against every
focused test).

    python selection.py MODULE_FILE OUT.json PYTEST_ARGS...   # the coverage pass (run by run.py)
"""

from __future__ import annotations

import ast
import json
import sys
import tempfile
from pathlib import Path

JIT_DECORATORS = {"njit", "jit", "vectorize", "guvectorize", "stencil", "cfunc", "generated_jit"}


class _Contexts:
    """A pytest plugin: one coverage context per test (its setup apart), and each test's duration."""

    def __init__(self, cov):
        self.cov = cov
        self.durations: dict[str, float] = {}
        self.nodeids: list[str] = []

    def pytest_collection_modifyitems(self, items) -> None:
        self.nodeids = [i.nodeid for i in items]

    def pytest_runtest_setup(self, item) -> None:
        self.cov.switch_context(f"setup:{item.nodeid}")

    def pytest_runtest_call(self, item) -> None:
        self.cov.switch_context(item.nodeid)

    def pytest_runtest_teardown(self, item) -> None:
        self.cov.switch_context(item.nodeid)

    def pytest_runtest_logreport(self, report) -> None:
        self.durations[report.nodeid] = self.durations.get(report.nodeid, 0.0) + report.duration


def measure(module_file: Path, out: Path, pytest_args: list[str]) -> int:
    """Run the tests under coverage of ``module_file`` only; write ``{"lines": {line: [contexts]},
    "durations": {nodeid: s}, "tests": [nodeid...]}`` to ``out``. Returns pytest's exit code."""
    import coverage

    with tempfile.TemporaryDirectory(prefix="angio-mutation-cov-") as tmp:
        cov = coverage.Coverage(data_file=f"{tmp}/cov", include=[str(module_file)], config_file=False)
        cov.start()  # before the package is imported: its import-time lines get the empty context
        import pytest

        plugin = _Contexts(cov)
        code = int(pytest.main(pytest_args, plugins=[plugin]))
        cov.stop()
        data = cov.get_data()
        measured = next((f for f in data.measured_files() if Path(f).resolve() == module_file.resolve()), None)
        lines = data.contexts_by_lineno(measured) if measured else {}
    out.write_text(
        json.dumps(
            {
                "lines": {str(k): sorted(v) for k, v in lines.items()},
                "durations": plugin.durations,
                "tests": plugin.nodeids,
            }
        )
    )
    return code


def _jit_spans(tree: ast.Module) -> list[tuple[int, int]]:
    spans = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef):
            for deco in node.decorator_list:
                target = deco.func if isinstance(deco, ast.Call) else deco
                name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
                if name in JIT_DECORATORS:
                    spans.append((node.lineno, node.end_lineno or node.lineno))
    return spans


def _statement_lines(tree: ast.Module, line: int) -> range:
    """The lines of the innermost statement holding ``line`` (of a compound statement, its header): a
    statement spread over lines may be recorded by coverage on any of them."""
    best: ast.stmt | None = None
    for node in ast.walk(tree):
        if isinstance(node, ast.stmt) and node.lineno <= line <= (node.end_lineno or node.lineno):
            if best is None or (node.lineno >= best.lineno and (node.end_lineno or 0) <= (best.end_lineno or 0)):
                best = node
    if best is None:
        return range(line, line + 1)
    body = getattr(best, "body", None)
    if isinstance(body, list) and body and body[0].lineno > line:  # the header of a compound statement
        first = min(
            [d.lineno for d in getattr(best, "decorator_list", [])] + [best.lineno]
        )  # a decorator runs at import
        return range(first, body[0].lineno)
    return range(best.lineno, (best.end_lineno or best.lineno) + 1)


class Selection:
    """The coverage pass's map, read: which tests a mutant on a given line must run."""

    def __init__(self, data: dict, source: str, jit: bool):
        self.lines = {int(k): v for k, v in data["lines"].items()}
        self.durations: dict[str, float] = data["durations"]
        self.tests: list[str] = data["tests"]
        self.tree = ast.parse(source)
        self.jit_spans = _jit_spans(self.tree) if jit else []

    def fastest_first(self, nodeids) -> list[str]:
        return sorted(set(nodeids), key=lambda n: (self.durations.get(n, 0.0), self.tests.index(n)))

    def for_line(self, line: int) -> tuple[str, list[str]]:
        """('all' | 'covered' | 'none', the tests to run, fastest first) for a mutant on ``line``."""
        if any(a <= line <= b for a, b in self.jit_spans):
            return "all", self.fastest_first(self.tests)
        contexts = {c for n in _statement_lines(self.tree, line) for c in self.lines.get(n, [])}
        if "" in contexts:
            return "all", self.fastest_first(self.tests)
        chosen = {c for c in contexts if not c.startswith("setup:")}
        files = {c.removeprefix("setup:").split("::")[0] for c in contexts if c.startswith("setup:")}
        chosen |= {t for t in self.tests if t.split("::")[0] in files}
        chosen &= set(self.tests)
        return ("covered" if chosen else "none"), self.fastest_first(chosen)


if __name__ == "__main__":
    sys.exit(measure(Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3:]))
