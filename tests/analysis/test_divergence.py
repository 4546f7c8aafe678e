"""analysis.divergence: the variants are the runs they say, and the growth figures recover known curves."""

from __future__ import annotations

import numpy as np
import pytest

from angio_sweep.analysis import divergence as dv
from angio_sweep.cli import main as cli
from angio_sweep.sweep.runlog import read_log


def test_growth_rate_and_first_time_recover_an_exponential():
    t = np.linspace(0.0, 10.0, 1001)
    r = 1e-9 * np.exp(2.5 * t)
    lam, t0, t1 = dv.growth_rate(t, r, lo=1e-6)
    assert lam == pytest.approx(2.5, rel=1e-10)
    assert 1e-9 * np.exp(2.5 * t0) > 1e-6 and 1e-9 * np.exp(2.5 * t1) < 1e-2
    assert dv.first_time(t, r, 1e-3) == pytest.approx(np.log(1e6) / 2.5, abs=0.01)
    assert np.isnan(dv.first_time(t, r, 1e12)) and np.isnan(dv.growth_rate(t, r, lo=1e3)[0])


def test_each_variant_differs_from_the_base_in_its_one_thing():
    args = ("tumour", 0.0, "off", 24, 0.002, 0.1)
    base = dv.variant_config(args[0], "base", *args[1:])
    perturbed = dv.variant_config(args[0], "eps1e-3", *args[1:])
    assert perturbed.cells.positions is not None and base.cells.positions is None
    assert dv.variant_config(args[0], "half", *args[1:]).time.dt == base.time.dt / 2
    assert dv.variant_config(args[0], "grid32", *args[1:]).grid.shape == [32, 32]
    assert dv.variant_config(args[0], "seed3", *args[1:]).seed == 3
    for bad in ("again", "epsilon", "grid"):
        with pytest.raises(ValueError, match="unknown variant"):
            dv.variant_config(args[0], bad, *args[1:])


def test_divergence_runs_through_the_runner_and_measures_the_moved_coordinate(tmp_path, capsys):
    argv = [
        "divergence",
        "tumour",
        "--grid",
        "24",
        "--t-end",
        "0.1",
        "--variants",
        "perturb,half",
        "--out",
        str(tmp_path),
    ]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    # one coordinate of one of the n cells moved by 1e-9: the RMS over the cells at t = 0 is 1e-9 / sqrt(n)
    from angio_sweep.sweep.runfile import read_run

    n_cells = read_run(next(tmp_path.glob("*.nc"))).sizes["cell"]
    assert f"initial {1e-9 / np.sqrt(n_cells):.2g}" in out and "half: cells RMS" in out
    finished = sum(e["event"] == "finish" for e in read_log(tmp_path))
    assert finished == 3
    assert cli.main(argv) == 0  # read back: nothing computed again
    assert sum(e["event"] == "finish" for e in read_log(tmp_path)) == finished
    assert cli.main([*argv[:-4], "--variants", "twice"]) == 2
    assert "unknown variant 'twice'" in capsys.readouterr().err
