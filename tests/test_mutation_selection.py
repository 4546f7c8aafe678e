"""The mutation driver's test selection (scripts/mutation/selection.py): which tests a mutant on a line
must run, from a coverage map. A wrong choice here makes false survivors or hides kills."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts" / "mutation"))

from selection import Selection  # noqa: E402

SOURCE = """\
LIMIT = 1

def f(a,
      b=2):
    if a and \\
            b:
        return 1
    return 2

@njit
def kernel(x):
    return x + 1
"""
TESTS = ["t.py::test_a", "t.py::test_b", "u.py::test_c", "u.py::test_d"]
DATA = {
    "lines": {
        "1": [""],
        "3": [""],
        "5": ["t.py::test_a", "setup:u.py::test_c"],
        "7": ["t.py::test_a"],
        "10": [""],
        "11": [""],
    },
    "durations": {"t.py::test_a": 0.2, "t.py::test_b": 0.1, "u.py::test_c": 0.3, "u.py::test_d": 0.05},
    "tests": TESTS,
}
FASTEST_FIRST = ["u.py::test_d", "t.py::test_b", "t.py::test_a", "u.py::test_c"]


def test_a_line_run_at_import_runs_every_test_fastest_first():
    selection = Selection(DATA, SOURCE, jit=False)
    assert selection.for_line(1) == ("all", FASTEST_FIRST)
    assert selection.for_line(4) == ("all", FASTEST_FIRST)  # a default on a def's second line


def test_a_line_runs_the_tests_that_execute_its_statement_and_the_files_whose_setup_does():
    selection = Selection(DATA, SOURCE, jit=False)
    # line 6 is the if's second line: coverage records the statement on line 5
    assert selection.for_line(6) == ("covered", ["u.py::test_d", "t.py::test_a", "u.py::test_c"])
    assert selection.for_line(7) == ("covered", ["t.py::test_a"])


def test_a_line_no_test_executes_runs_nothing():
    assert Selection(DATA, SOURCE, jit=False).for_line(8) == ("none", [])


def test_a_line_in_a_compiled_kernel_runs_every_test_when_the_jit_is_on():
    assert Selection(DATA, SOURCE, jit=True).for_line(12) == ("all", FASTEST_FIRST)
    assert Selection(DATA, SOURCE, jit=False).for_line(12) == ("none", [])
