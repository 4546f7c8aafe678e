"""plan: sweep axes expand to exactly the expected runs; ids are stable and specific; the loader only
ever raises ConfigError; paired runs share the initial draw and the noise."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import experiment_text
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from angio_sweep.config.errors import ConfigError
from angio_sweep.config.schema import GaussianVegf, LinearVegf, NoVegf
from angio_sweep.config.steppers import PointwiseStepper, SemiImplicitStepper
from angio_sweep.model.cells import GridGeometry
from angio_sweep.simulation.simulate import build_cells, run
from angio_sweep.sweep.experiment import experiment_from_document, load_experiment
from angio_sweep.sweep.plan import key_problem

BASE = experiment_text("s", seed=5)


def sweep(tmp_path: Path, text: str):
    path = tmp_path / "s.toml"
    path.write_text(BASE + text)
    return load_experiment(path)


def axis(name, key, values, labels=None) -> str:
    text = f'[[sweep.axes]]\nname = "{name}"\nkey = "{key}"\nvalues = {values}\n'
    return text + (f"labels = {labels}\n" if labels else "")


# --- expansion -------------------------------------------------------------------------


def test_no_sweep_is_one_run_without_axes(tmp_path):
    exp = sweep(tmp_path, "")
    assert exp.sweep.dims == () and len(exp.runs) == 1 and exp.sweep.runs[0].coords == {}
    assert exp.runs[0].seed == 5


def test_product_of_two_axes_in_file_order_last_fastest(tmp_path):
    exp = sweep(tmp_path, axis("mu", "params.mu", "[1.0, 10.0, 100.0]") + axis("a1", "params.a1", "[5.0, 20.0]"))
    assert exp.sweep.dims == ("mu", "a1") and exp.sweep.shape == (3, 2)
    got = [(r.index, r.coords, r.config.params.mu, r.config.params.a1) for r in exp.sweep.runs]
    expected = [
        ((i, j), {"mu": mu, "a1": a1}, mu, a1)
        for (i, mu), (j, a1) in itertools.product(enumerate([1.0, 10.0, 100.0]), enumerate([5.0, 20.0]))
    ]
    assert got == expected
    assert all(r.config.params.M == 1.0 for r in exp.sweep.runs)  # untouched keys keep the scene's values


def test_zipped_keys_vary_together(tmp_path):
    text = (
        '[[sweep.axes]]\nname = "grid"\nkeys = ["grid.shape", "time.dt"]\n'
        'values = [[[16, 16], 0.002], [[32, 32], 0.001]]\nlabels = ["coarse", "fine"]\n'
    )
    exp = sweep(tmp_path, text)
    assert exp.sweep.shape == (2,)
    assert [(r.coords["grid"], r.config.grid.shape, r.config.time.dt) for r in exp.sweep.runs] == [
        ("coarse", [16, 16], 0.002),
        ("fine", [32, 32], 0.001),
    ]


def test_replicates_and_seeds(tmp_path):
    exp = sweep(tmp_path, "[sweep]\nreplicates = 3\n")
    assert exp.sweep.dims == ("seed",) and [r.config.seed for r in exp.sweep.runs] == [5, 6, 7]
    assert [r.coords for r in exp.sweep.runs] == [{"seed": 5}, {"seed": 6}, {"seed": 7}]
    exp = sweep(tmp_path, "[sweep]\nseeds = [0, 11]\n")
    assert [r.config.seed for r in exp.sweep.runs] == [0, 11]


def test_product_zip_and_replicates_combined(tmp_path):
    text = (
        "[sweep]\nreplicates = 2\n"
        + axis("mu", "params.mu", "[1.0, 10.0]")
        + '[[sweep.axes]]\nname = "grid"\nkeys = ["grid.shape", "time.dt"]\n'
        "values = [[[16, 16], 0.002], [[32, 32], 0.001], [[64, 64], 0.0005]]\nlabels = [16, 32, 64]\n"
    )
    exp = sweep(tmp_path, text)
    assert exp.sweep.dims == ("mu", "grid", "seed") and exp.sweep.shape == (2, 3, 2)
    got = {(c.params.mu, c.grid.shape[0], c.time.dt, c.seed) for c in exp.runs}
    expected = {
        (mu, n, dt, seed) for mu in (1.0, 10.0) for n, dt in ((16, 0.002), (32, 0.001), (64, 0.0005)) for seed in (5, 6)
    }
    assert got == expected and len(exp.runs) == 12


def test_vegf_profiles_as_an_axis(tmp_path):
    values = '[{kind = "none"}, {kind = "linear", slope = [100.0, 0.0]}, {kind = "gaussian", amplitude = 5.0}]'
    exp = sweep(tmp_path, axis("vegf", "vegf", values, '["none", "linear", "tumour"]'))
    none, linear, tumour = exp.runs
    assert isinstance(none.vegf, NoVegf)
    assert isinstance(linear.vegf, LinearVegf) and linear.vegf.slope == [100.0, 0.0]
    # the same kind as the scene's merges into its profile; another kind replaces it
    assert isinstance(tumour.vegf, GaussianVegf) and (tumour.vegf.amplitude, tumour.vegf.rate) == (5.0, 0.001)
    assert [r.coords["vegf"] for r in exp.sweep.runs] == ["none", "linear", "tumour"]


def test_tables_with_distinct_kinds_label_themselves(tmp_path):
    exp = sweep(tmp_path, axis("vegf", "vegf", '[{kind = "none"}, {kind = "linear", slope = [1.0, 0.0]}]'))
    assert exp.sweep.axes[0].labels == ("none", "linear")


def test_a_list_value_is_one_value_never_an_axis(tmp_path):
    exp = sweep(tmp_path, axis("centre", "vegf.centre", "[[50.0, 0.0], [40.0, 5.0]]", '["far", "near"]'))
    assert [c.vegf.centre for c in exp.runs] == [[50.0, 0.0], [40.0, 5.0]]
    exp = sweep(tmp_path, "")
    assert exp.runs[0].vegf.centre == [50.0, 0.0] and len(exp.runs) == 1


def test_field_model_and_stepper_as_axes(tmp_path):
    exp = sweep(tmp_path, axis("M", "params.M", "[0.0, 1.0]"))
    assert [type(c.stepper) for c in exp.runs] == [PointwiseStepper, SemiImplicitStepper]  # "auto" per run
    text = axis("stepper", "stepper", '[{name = "semi-implicit"}, {name = "pypde", solver = "implicit"}]')
    exp = sweep(tmp_path, text)
    assert [c.stepper.name for c in exp.runs] == ["semi-implicit", "pypde"]
    assert exp.sweep.axes[0].labels == ("semi-implicit", "pypde")


def test_key_paths():
    assert key_problem("params.mu") is None and key_problem("vegf.amplitude") is None
    assert key_problem("stepper.cg_rtol") is None and key_problem("grid.shape") is None
    assert key_problem("vegf") is None
    assert "did you mean 'mu'" in key_problem("params.mue")
    assert "names no setting" in key_problem("vegf.slopes")
    assert "cannot be swept" in key_problem("name")


# --- ids -------------------------------------------------------------------------------


def test_ids_are_the_same_in_another_process(tmp_path):
    exp = sweep(tmp_path, "[sweep]\nreplicates = 2\n" + axis("mu", "params.mu", "[1.0, 10.0]"))
    code = (
        "import json, sys; from angio_sweep.sweep.experiment import load_experiment; "
        "print(json.dumps([r.run_id for r in load_experiment(sys.argv[1]).sweep.runs]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(exp.path)],
        capture_output=True,
        text=True,
        check=True,
        env={"PYTHONHASHSEED": "999", "PATH": ""},
    )
    assert json.loads(out.stdout) == [r.run_id for r in exp.sweep.runs]
    assert len(set(json.loads(out.stdout))) == 4


def test_ids_change_exactly_where_a_resolved_value_changes(tmp_path):
    before = sweep(tmp_path, axis("mu", "params.mu", "[1.0, 10.0]") + axis("M", "params.M", "[0.0, 1.0]"))
    after = sweep(tmp_path, axis("mu", "params.mu", "[1.0, 20.0]") + axis("M", "params.M", "[0.0, 1.0]"))
    ids_before = {tuple(r.coords.values()): r.run_id for r in before.sweep.runs}
    ids_after = {tuple(r.coords.values()): r.run_id for r in after.sweep.runs}
    assert ids_before[(1.0, 0.0)] == ids_after[(1.0, 0.0)] and ids_before[(1.0, 1.0)] == ids_after[(1.0, 1.0)]
    assert set(ids_before.values()).isdisjoint({ids_after[(20.0, 0.0)], ids_after[(20.0, 1.0)]})
    # a change outside the axes changes every id
    text = axis("mu", "params.mu", "[1.0, 10.0]") + axis("M", "params.M", "[0.0, 1.0]")
    other = sweep(tmp_path, text + "[checks]\nf_lower = -0.4\n")
    assert set(ids_before.values()).isdisjoint(r.run_id for r in other.sweep.runs)


def test_labels_do_not_enter_the_id(tmp_path):
    a = sweep(tmp_path, axis("mu", "params.mu", "[1.0, 10.0]", '["low", "high"]'))
    b = sweep(tmp_path, axis("rate", "params.mu", "[1.0, 10.0]"))
    assert [r.run_id for r in a.sweep.runs] == [r.run_id for r in b.sweep.runs]


# --- paired comparisons ------------------------------------------------------------------


def test_deterministic_variants_share_initial_cells_and_noise(tmp_path):
    exp = sweep(tmp_path, axis("M", "params.M", "[0.0, 1.0]") + axis("mu", "params.mu", "[1.0, 100.0]"))
    configs = exp.runs
    systems = []
    for config in configs:
        geometry = GridGeometry.from_bounds(config.grid.domain, config.grid.shape)
        systems.append(build_cells(config, geometry))
    first = systems[0]
    draws = [s.noise.draw().copy() for s in systems]
    for system, draw in zip(systems[1:], draws[1:]):
        np.testing.assert_array_equal(system.x, first.x)
        np.testing.assert_array_equal(draw, draws[0])
    # and in whole runs: the initial cells are identical, the first step (taken on f = 1 everywhere, so
    # with the same drift and the same noise) agrees to round-off; later the field models differ
    # at one sensing order (pointwise-exact defaults to 2, the semi-implicit stepper to 4)
    same_order = configs[2].model_copy(update={"stepper": configs[2].stepper.model_copy(update={"space_order": 2})})
    ode, pde = run(configs[0]), run(same_order)  # mu = 1, M = 0 and M = 1
    np.testing.assert_array_equal(ode.position.isel(cell_time=0).values, pde.position.isel(cell_time=0).values)
    np.testing.assert_allclose(
        ode.position.isel(cell_time=1).values, pde.position.isel(cell_time=1).values, rtol=1e-12, atol=1e-12
    )
    assert not np.array_equal(ode.f.values[-1], pde.f.values[-1])


def test_a_different_seed_draws_different_cells(tmp_path):
    a, b = sweep(tmp_path, "[sweep]\nreplicates = 2\n").runs
    ga = GridGeometry.from_bounds(a.grid.domain, a.grid.shape)
    assert not np.array_equal(build_cells(a, ga).x, build_cells(b, ga).x)


# --- property tests of the loader -----------------------------------------------------------

SAFE_PARAMS = ["mu", "a1", "a2", "a3", "a4", "q0", "F_rep", "F_att", "noise", "M_q"]
HEADER = {
    "experiment": {"name": "h", "scene": "tumour"},
    "grid": {"shape": [16, 16]},
    "time": {"t_end": 0.02},
    "output": {"field_interval": 0.01, "cell_interval": 0.01},
}


@st.composite
def valid_sweeps(draw):
    keys = draw(st.lists(st.sampled_from(SAFE_PARAMS), min_size=0, max_size=3, unique=True))
    axes = []
    for key in keys:
        values = draw(
            st.lists(
                st.floats(0.0, 50.0, allow_nan=False).map(lambda v: round(v, 3)), min_size=1, max_size=3, unique=True
            )
        )
        axes.append({"name": f"ax_{key}", "key": f"params.{key}", "values": values})
    section: dict = {"axes": axes}
    replicates = draw(st.one_of(st.none(), st.integers(1, 3)))
    if replicates is not None:
        section["replicates"] = replicates
    if not axes and replicates is None:
        section["seeds"] = draw(st.lists(st.integers(0, 10**6), min_size=1, max_size=3, unique=True))
    return {**HEADER, "sweep": section}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_sweeps())
def test_random_valid_sweeps_expand_to_the_product(document):
    exp = experiment_from_document(document, "h.toml")
    section = document["sweep"]
    sizes = [len(a["values"]) for a in section["axes"]]
    n_seeds = section.get("replicates") or len(section.get("seeds", [])) or 1
    assert len(exp.runs) == math.prod(sizes) * n_seeds
    assert len({r.run_id for r in exp.sweep.runs}) == len(exp.runs)
    for planned in exp.sweep.runs:
        for a, i in zip(section["axes"], planned.index):
            assert getattr(planned.config.params, a["key"].split(".")[1]) == a["values"][i]


KEYS = [
    "experiment",
    "name",
    "scene",
    "seed",
    "params",
    "mu",
    "M",
    "vegf",
    "kind",
    "grid",
    "shape",
    "time",
    "dt",
    "t_end",
    "sweep",
    "axes",
    "key",
    "keys",
    "values",
    "labels",
    "replicates",
    "seeds",
    "stepper",
    "output",
    "cells",
    "count",
    "tumour",
    "params.mu",
    "vegf.amplitude",
    "none",
    "linear",
    "gaussian",
    "",
]
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True),
    st.sampled_from(KEYS),
    st.text(max_size=5),
)
junk = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(KEYS), inner, max_size=4)),
    max_leaves=25,
)


def _graft(document: dict, extra) -> dict:
    """A valid header with junk grafted on, so that the junk gets past the first checks."""
    out = json.loads(json.dumps(HEADER))
    if isinstance(extra, dict):
        for key, value in extra.items():
            if isinstance(out.get(key), dict) and isinstance(value, dict):
                out[key].update(value)
            else:
                out[key] = value
    return out


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.one_of(
        junk,
        junk.map(lambda j: _graft(HEADER, j)),
        junk.map(lambda j: _graft(HEADER, {"sweep": {"axes": [j] if not isinstance(j, list) else j}})),
        junk.map(lambda j: _graft(HEADER, {"sweep": {"axes": [{"name": "a", "key": "params.mu", "values": j}]}})),
    )
)
def test_junk_documents_raise_only_config_error(document):
    try:
        exp = experiment_from_document(document, "junk.toml")
    except ConfigError as err:
        assert str(err).startswith("junk.toml: ")
    else:
        assert len(exp.runs) >= 1


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=200))
def test_junk_bytes_raise_only_config_error(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("junk") / "junk.toml"
    path.write_bytes(data)
    with pytest.raises(ConfigError):
        load_experiment(path)


# --- conflicts and duplicates: rejected in every order, with the first conflict's message ---------

VEGF_AXIS = axis("v", "vegf", '[{kind = "none"}, {kind = "gaussian", amplitude = 1.0}]')
AMP_AXIS = axis("amp", "vegf.amplitude", "[10.0, 20.0]")
MU_AXIS = axis("mu", "params.mu", "[1.0, 10.0]")
MU2_AXIS = axis("mu2", "params.mu", "[3.0, 30.0]")


def problems_of(tmp_path, text) -> list[str]:
    with pytest.raises(ConfigError) as err:
        sweep(tmp_path, text)
    return err.value.problems


@pytest.mark.parametrize("order", [("v", "amp"), ("amp", "v")], ids=["parent-first", "child-first"])
def test_a_parent_key_and_its_child_on_two_axes_conflict_in_either_order(tmp_path, order):
    texts = {"v": VEGF_AXIS, "amp": AMP_AXIS}
    problems = problems_of(tmp_path, texts[order[0]] + texts[order[1]])
    assert problems[0] == (
        f"axes '{order[0]}' and '{order[1]}' conflict: both set 'vegf' ('vegf.amplitude' is part of it)"
    ), f"rule: a key and a part of it on two axes conflict, whichever comes first ({order}); got {problems}"


@pytest.mark.parametrize("order", [("mu", "mu2"), ("mu2", "mu")])
def test_one_key_on_two_axes_conflicts_in_either_order(tmp_path, order):
    texts = {"mu": MU_AXIS, "mu2": MU2_AXIS}
    problems = problems_of(tmp_path, texts[order[0]] + texts[order[1]])
    assert problems == [f"axes '{order[0]}' and '{order[1]}' conflict: both set 'params.mu'"], (
        f"rule: two axes may not set one key ({order}); got {problems}"
    )


@pytest.mark.parametrize(
    "keys", [["vegf", "vegf.amplitude"], ["vegf.amplitude", "vegf"]], ids=["parent-first", "child-first"]
)
def test_a_parent_key_and_its_child_zipped_in_one_axis_conflict_in_either_order(tmp_path, keys):
    text = (
        f'[[sweep.axes]]\nname = "zz"\nkeys = {json.dumps(keys)}\n'
        'values = [[{kind = "gaussian"}, 1.0], [{kind = "gaussian"}, 2.0]]\nlabels = ["a", "b"]\n'
    )
    if keys[0] != "vegf":
        text = text.replace('[{kind = "gaussian"}, 1.0]', '[1.0, {kind = "gaussian"}]')
        text = text.replace('[{kind = "gaussian"}, 2.0]', '[2.0, {kind = "gaussian"}]')
    problems = problems_of(tmp_path, text)
    assert problems[0].startswith("'sweep.axes[0].keys': 'vegf.amplitude' is part of 'vegf'"), (
        f"rule: the keys zipped in one axis may not overlap, in either order ({keys}); got {problems}"
    )


def test_one_key_twice_in_one_axis_is_rejected(tmp_path):
    text = (
        '[[sweep.axes]]\nname = "zz"\nkeys = ["params.mu", "params.mu"]\n'
        'values = [[1.0, 2.0], [3.0, 4.0]]\nlabels = ["a", "b"]\n'
    )
    assert (
        problems_of(tmp_path, text)[0] == "'sweep.axes[0].keys': expected distinct keys, got ['params.mu', 'params.mu']"
    ), "rule: one axis may not set one key twice"


@pytest.mark.parametrize("first,second", [(MU_AXIS, AMP_AXIS), (AMP_AXIS, MU_AXIS)], ids=["mu-first", "amp-first"])
def test_two_axes_of_one_name_are_rejected_at_the_second(tmp_path, first, second):
    second = second.replace('name = "amp"', 'name = "mu"') if 'name = "amp"' in second else second
    first = first.replace('name = "amp"', 'name = "mu"')
    problems = problems_of(tmp_path, first + second)
    assert problems[0] == "'sweep.axes[1].name': expected a name not used by another axis, got 'mu' again", (
        f"rule: axis names are unique, the repeat is named; got {problems}"
    )


@pytest.mark.parametrize("order", [("cg", "mu"), ("mu", "cg")])
def test_duplicate_runs_across_axes_are_rejected_with_the_first_pair(tmp_path, order):
    texts = {"cg": axis("cg", "stepper.cg_rtol", "[1e-9, 1e-10]"), "mu": MU_AXIS}  # cg_rtol is unused when M = 0
    problems = problems_of(tmp_path, "[params]\nM = 0.0\n" + texts[order[0]] + texts[order[1]])
    labels = {"cg": ("cg=1e-09", "cg=1e-10"), "mu": ("mu=1", "mu=1")}
    a, b = (" ".join(labels[name][i] for name in order) for i in (0, 1))
    assert problems[0].startswith(f"duplicate runs: {a} and {b} resolve to the same configuration"), (
        f"rule: points of different axes that resolve to one configuration are rejected ({order}); got {problems}"
    )
    assert sum(p.startswith("duplicate runs") for p in problems) == 2, problems


@pytest.mark.parametrize("order", list(itertools.permutations(["mu", "v", "amp", "mu2"])))
def test_the_first_conflict_in_file_order_comes_first_whatever_the_order(tmp_path, order):
    texts = {"mu": MU_AXIS, "mu2": MU2_AXIS, "v": VEGF_AXIS, "amp": AMP_AXIS}
    problems = problems_of(tmp_path, "".join(texts[n] for n in order))
    pos = {n: i for i, n in enumerate(order)}
    expected = sorted(
        [("mu", "mu2", "'params.mu'"), ("v", "amp", "'vegf' ('vegf.amplitude' is part of it)")],
        key=lambda c: min(pos[c[0]], pos[c[1]]),
    )
    want = [
        f"axes '{x}' and '{y}' conflict: both set {what}"
        for a, b, what in expected
        for x, y in [sorted((a, b), key=pos.get)]
    ]
    assert problems == want, (
        f"rule: every conflict is reported, the first in file order first ({order}); got {problems}"
    )


# --- where a problem occurs, and the size limits ----------------------------------------------------

SHAPE = {"a": 2, "b": 3}


@pytest.mark.parametrize(
    "failing,where",
    [
        ([{"a": i, "b": j} for i in range(2) for j in range(3)], ""),
        ([{"a": 1, "b": 0}, {"a": 1, "b": 1}, {"a": 1, "b": 2}], " (in the 3 runs where a=1)"),
        ([{"a": 0, "b": 1}], " (in the 1 run where a=0 b=1)"),
        ([{"a": 1, "b": 0}, {"a": 1, "b": 1}], " (in 2 of 6 runs: a=1 b=0; a=1 b=1)"),
        ([{"a": 0, "b": 0}, {"a": 1, "b": 1}], " (in 2 of 6 runs: a=0 b=0; a=1 b=1)"),
        ([{"a": 0, "b": 0}, {"a": 1, "b": 1}, {"a": 0, "b": 2}], " (in 3 of 6 runs: a=0 b=0; a=1 b=1 and 1 more)"),
    ],
)
def test_a_problem_names_the_runs_it_occurs_in(failing, where):
    from angio_sweep.sweep.plan import _where

    assert _where(failing, SHAPE, 6) == where, (
        "rule: a problem names its runs: none if all, the sub-grid if exactly one, else two of them and a count"
    )


def test_a_sweep_of_more_than_max_runs_is_rejected_before_expansion(tmp_path):
    from angio_sweep.sweep.plan import MAX_RUNS

    n = 317  # 317 * 316 = 100172 > MAX_RUNS
    text = axis("a", "params.mu", [float(i + 1) for i in range(n)]) + axis(
        "b", "params.M", [float(i) for i in range(n - 1)]
    )
    assert MAX_RUNS == 100_000
    assert problems_of(tmp_path, text) == [f"'sweep': expected at most {MAX_RUNS} runs, got {n * (n - 1)}"], (
        "rule: a sweep larger than MAX_RUNS is rejected, with its size"
    )


def test_more_than_ten_duplicate_runs_are_counted_not_listed(tmp_path):
    values = [10.0 ** -(6 + i) for i in range(12)]  # cg_rtol is unused when M = 0: 11 duplicates of the first
    problems = problems_of(tmp_path, "[params]\nM = 0.0\n" + axis("cg", "stepper.cg_rtol", values))
    assert sum(p.startswith("duplicate runs:") for p in problems) == 10, "rule: at most ten duplicates are listed"
    assert problems[-1] == "... and 1 more duplicate runs", "rule: the duplicates past ten are counted"


# --- messages, to the character (survivors of the mutation run) --------------------------------------


def test_a_key_into_a_value_names_the_value():
    from angio_sweep.sweep.plan import key_problem

    assert key_problem("params.mu.x") == "'params.mu.x' names no setting: 'params.mu' is a value, not a section"
    assert key_problem("grid.shape.x.y") == "'grid.shape.x.y' names no setting: 'grid.shape' is a value, not a section"


def test_a_long_value_is_cut_to_the_limit_with_an_ellipsis():
    from angio_sweep.sweep.plan import _short

    text = _short(list(range(1000)))
    assert len(text) == 200 and text.endswith(" ...") and text.startswith("[0, 1, 2")
    assert _short("x" * 10, limit=12) == repr("x" * 10)  # 12 characters with its quotes: kept whole
    assert _short("x" * 11, limit=12) == repr("x" * 11)[:8] + " ..."


def test_a_problem_in_some_runs_of_a_sweep_names_them(tmp_path):
    """The runs counted by the product of every axis: 2 x 2 = 4, the problem in 2 of them."""
    text = axis("mu", "params.mu", [1.0, -1.0]) + axis("M", "params.M", [0.0, 1.0])
    assert problems_of(tmp_path, text) == [
        "'params.mu': expected a number in [0, inf), got -1.0 (in the 2 runs where mu=-1.0)"
    ]
