"""cli: --sel DIM=LABEL chooses along sweep dims before ensemble and plot, and along a run variable's own
dims before sensitivity; a multi-axis ensemble says which dims are left and how to select them."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from angio_sweep.analysis.ensemble import ensemble_table
from angio_sweep.analysis.selection import parse_selections, resolve
from angio_sweep.cli import main as cli
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.runner import SweepOptions, run_sweep

SWEEP = """
[experiment]
name = "sel"
scene = "tumour"
[grid]
shape = [16, 16]
[time]
t_end = 0.04
[output]
field_interval = 0.02
[sweep]
replicates = 2
[[sweep.axes]]
name = "mu"
key = "params.mu"
values = [1.0, 10.0]
[[sweep.axes]]
name = "vegf"
key = "vegf"
values = [{kind = "none"}, {kind = "linear", slope = [100.0, 0.0]}]
labels = ["none", "linear"]
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("sel")
    path = root / "sel.toml"
    path.write_text(SWEEP)
    run_sweep(load_experiment(path), SweepOptions(out_dir=root / "out", mode="serial", quiet=True))
    return root / "out"


def test_labels_match_by_type_and_misspellings_get_a_suggestion():
    coords = {"mu": np.array([1.0, 10.0]), "vegf": np.array(["none", "linear"], dtype=object)}
    assert resolve([("mu", "10"), ("vegf", "linear")], coords) == {"mu": 10.0, "vegf": "linear"}
    assert resolve([("params.mu", "1e1")], coords, {"mu": ("params.mu",)}) == {"mu": 10.0}
    with pytest.raises(ValueError, match=r"--sel vegf=linaer: no label 'linaer' on 'vegf' \(did you mean 'linear'\?\)"):
        resolve([("vegf", "linaer")], coords)
    with pytest.raises(ValueError, match=r"--sel mux=1: no dimension 'mux' \(did you mean 'mu'\?\); expected one of"):
        resolve([("mux", "1")], coords)
    with pytest.raises(ValueError, match="--sel mu: expected DIM=LABEL"):
        parse_selections(["mu"])


def test_ensemble_of_a_multi_axis_sweep_says_which_dims_are_left(folder, capsys):
    assert cli.main(["ensemble", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "the statistics are over 'seed'; the sweep dims 'mu', 'vegf' are left: select one label of each" in err
    assert "--sel mu=1 --sel vegf=none (labels: mu: 1, 10; vegf: none, linear), or compare along one with --by" in err
    assert cli.main(["ensemble", str(folder), "--by", "mu"]) == 2
    assert "for each label of 'mu'; the sweep dim 'vegf' is left" in capsys.readouterr().err


def test_ensemble_with_sel_selects_before_the_statistics(folder, capsys):
    assert cli.main(["ensemble", str(folder), "--by", "mu", "--sel", "vegf=linear", "--metrics", "leading_x"]) == 0
    out = capsys.readouterr().out
    assert "sel, vegf = linear, mean and standard error over 'seed'" in out
    rows = [line for line in out.splitlines() if line.startswith("| leading_x")]
    assert len(rows) == 2 and "| 1.0 | 2 |" in rows[0] and "| 10.0 | 2 |" in rows[1]
    assert cli.main(["ensemble", str(folder), "--sel", "params.mu=10", "--sel", "vegf=none"]) == 0
    assert "sel, mu = 10.0, vegf = none," in capsys.readouterr().out
    assert cli.main(["ensemble", str(folder), "--sel", "vegf=tumour"]) == 2
    assert "--sel vegf=tumour: no label 'tumour' on 'vegf'; its labels: none, linear" in capsys.readouterr().err


def test_ensemble_table_names_only_the_dims_it_was_given():
    values = xr.Dataset({"a": (("time", "M", "seed"), np.ones((1, 2, 3)))}, coords={"time": [1.0], "M": [0.0, 1.0]})
    with pytest.raises(ValueError) as err:
        ensemble_table(values, ["a"], [1.0])
    assert "dims ['M'] besides 'seed'; select one label of each first" in str(err.value)
    assert "None" not in str(err.value)


def test_plot_with_sel_draws_the_selected_runs_into_a_folder_of_their_own(folder, capsys):
    assert cli.main(["plot", str(folder), "--sel", "vegf=linear", "--kind", "facets"]) == 0
    written = capsys.readouterr().out.split()
    assert written and all("figures/vegf=linear/" in w for w in written)
    assert any(w.endswith("facets_mu-x-seed.png") for w in written)
    assert cli.main(["plot", str(folder), "--sel", "vegf=tumor"]) == 2
    assert "no label 'tumor' on 'vegf'" in capsys.readouterr().err
