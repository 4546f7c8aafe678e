"""angio-sweep bench-probe: every case with the probe off and on, their ratio, and the child's own cost."""

from __future__ import annotations

import re

import pytest

from angio_sweep.cli import main as cli


@pytest.mark.slow  # ten fresh processes of the command line
def test_bench_probe_prints_each_case_off_and_on_with_the_ratio(capsys):
    assert cli.main(["bench-probe", "--runs", "2", "--repeat", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("bench-probe: 2 runs, median of 1 fresh processes each")
    cases = ("status, indexed", "run resume, indexed", "status, no index", "run resume, no index", "run --verify")
    for case, line in zip(cases, lines[1:6]):
        assert re.fullmatch(rf"  {re.escape(case)}.* [\d.]+ s \| +[\d.]+ s \| +[\d.]+", line), line
    assert re.fullmatch(r"  run --verify / run resume \(probe on\): [\d.]+", lines[6])
    assert re.fullmatch(
        r"  the child: -?[\d.]+ s to start, then -?[\d.]+ ms per file \(-?[\d.]+ ms reading its data\)", lines[7]
    )


def test_bench_probe_refuses_too_few_runs(capsys):
    assert cli.main(["bench-probe", "--runs", "1"]) == 2
    assert "--runs must be at least 2" in capsys.readouterr().err
