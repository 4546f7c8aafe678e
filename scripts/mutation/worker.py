"""One mutant, tested: written into the scratch copy (cosmic-ray's own mutation code, the file restored
afterwards), then the tests that execute it (``selection``), run by the warm pytest (``forkserver``)."""

from __future__ import annotations

import contextlib
import difflib
import traceback
from pathlib import Path

import cosmic_ray.plugins
from cosmic_ray.mutating import use_mutation
from cosmic_ray.work_item import TestOutcome, WorkerOutcome, WorkResult
from forkserver import Client
from selection import Selection

NOT_EXECUTED = "not executed by any focused test"
USAGE_ERRORS = {4, 5}  # pytest.ExitCode.USAGE_ERROR, NO_TESTS_COLLECTED


def _diff(before: str, after: str, path: Path) -> str:
    return "\n".join(
        difflib.unified_diff(
            before.splitlines(), after.splitlines(), fromfile=f"a{path}", tofile=f"b{path}", lineterm=""
        )
    )


def tests_to_run(item, selection: Selection, every: bool) -> tuple[str, list[str]]:
    """('all' | 'covered' | 'none', node ids) for this work item; ``every``: all focused tests regardless."""
    if every:
        return "all", selection.fastest_first(selection.tests)
    spec = item.mutations[0]
    kinds, chosen = set(), set()
    for line in range(spec.start_pos[0], spec.end_pos[0] + 1):
        kind, tests = selection.for_line(line)
        kinds.add(kind)
        chosen |= set(tests)
    kind = "all" if "all" in kinds else "covered" if chosen else "none"
    return kind, selection.fastest_first(chosen)


def test_mutant(
    item, client: Client, selection: Selection, base_args: list[str], timeout: float, log: Path, every: bool = False
) -> tuple[WorkResult, float, str, int]:
    """(result, CPU s of its tests, how the tests were chosen, how many ran) for one work item; a
    timeout is recorded as cosmic-ray does (killed, output 'timeout'), and ``run.py`` keeps it apart."""
    spec = item.mutations[0]
    kind, tests = tests_to_run(item, selection, every)
    try:
        operator = cosmic_ray.plugins.get_operator(spec.operator_name)(**getattr(spec, "operator_args", {}))
        with use_mutation(spec.module_path, operator, spec.occurrence) as (before, after):
            if after is None:
                return WorkResult(worker_outcome=WorkerOutcome.NO_TEST), 0.0, kind, 0
            diff = _diff(before, after, spec.module_path)
            if kind == "none":
                result = WorkResult(
                    output=NOT_EXECUTED,
                    diff=diff,
                    test_outcome=TestOutcome.SURVIVED,
                    worker_outcome=WorkerOutcome.NORMAL,
                )
                return result, 0.0, kind, 0
            files = list(dict.fromkeys(t.split("::")[0] for t in tests))
            code, cpu = client.run([*base_args, *files], tests, log, timeout)
            output = "timeout" if code is None else _tail(log)
            if code in USAGE_ERRORS:  # pytest's usage error or no test collected: the driver's fault, not a kill
                return WorkResult(output=output, diff=diff, worker_outcome=WorkerOutcome.EXCEPTION), cpu, kind, 0
            outcome = TestOutcome.SURVIVED if code == 0 else TestOutcome.KILLED
            result = WorkResult(output=output, diff=diff, test_outcome=outcome, worker_outcome=WorkerOutcome.NORMAL)
            return result, cpu, kind, len(tests)
    except Exception:  # recorded, as cosmic-ray does, so that one broken mutant does not stop the run
        failed = WorkResult(
            output=traceback.format_exc(), test_outcome=TestOutcome.INCOMPETENT, worker_outcome=WorkerOutcome.EXCEPTION
        )
        return failed, 0.0, kind, 0


def _tail(log: Path, chars: int = 4000) -> str:
    with contextlib.suppress(OSError):
        return log.read_text(errors="replace")[-chars:]
    return ""
