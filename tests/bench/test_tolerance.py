"""bench.tolerance end to end on a coarse grid: its runs go through the sweep runner and a second call reads them."""

from __future__ import annotations

import pytest

from angio_sweep.bench import tolerance
from angio_sweep.sweep.runlog import read_log


def test_tolerance_compares_each_value_with_the_reference_and_the_time_error(tmp_path, capsys):
    argv = ["--tumour", "32", "--t-end", "0.1", "--key", "h_tol", "1e-8", "1e-4", "--out", str(tmp_path)]
    assert tolerance.main(argv) == 0
    out = capsys.readouterr().out
    assert "time error (2 dt against dt)" in out and out.count("change from the reference") == 2
    # h_tol 1e-8 is the default: the same run as the reference, so no change at all
    same = next(line for line in out.splitlines() if "change from the reference" in line)
    assert "f RMS 0.0e+00" in same and "cells RMS 0.0e+00" in same
    finished = [sum(e["event"] == "finish" for e in read_log(tmp_path / f)) for f in ("reference", "h_tol")]
    assert finished == [2, 2]
    assert tolerance.main(argv) == 0  # everything read back, nothing computed again
    assert [sum(e["event"] == "finish" for e in read_log(tmp_path / f)) for f in ("reference", "h_tol")] == finished
    with pytest.raises(SystemExit):
        tolerance.main(["--tumour", "32", "--key", "cg_rtol", "tight"])
