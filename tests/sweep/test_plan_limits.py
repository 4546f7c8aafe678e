"""The sweep section's limits, to the value: seeds at the edges of 64 bits, replicates that would pass
them, zipped keys, labels, the hint for a [[sweep.zip]] section, and the records being immutable."""

from __future__ import annotations

import dataclasses

import pytest

from angio_sweep.config.errors import ConfigError
from angio_sweep.config.schema import SEED_LIMIT
from angio_sweep.sweep.plan import UNSWEEPABLE, ZIP_HINT, Axis, Sweep, key_problem, parse_sweep, sweep_axes


def problems(section: dict, base_seed: int = 0) -> list[str]:
    return sweep_axes(section, base_seed)[1]


def test_the_seed_limit_is_2_to_the_63():
    assert SEED_LIMIT == 2**63


@pytest.mark.parametrize("seeds", [[0], [SEED_LIMIT - 1], [0, 5, 7]])
def test_seeds_from_0_to_below_2_to_the_63_are_taken(seeds):
    (axis,) = parse_sweep({"seeds": seeds})
    assert axis.values == tuple(seeds) and axis.labels == tuple(seeds) and axis.keys == ("seed",)


@pytest.mark.parametrize("seeds", [[], [-1], [SEED_LIMIT], [1.0], "1", [True]])
def test_seeds_outside_64_bits_or_not_a_list_of_integers_are_refused(seeds):
    (problem,) = problems({"seeds": seeds})
    assert problem.startswith("'sweep.seeds': expected a non-empty list of integers with 0 <= seed < 2**63")


def test_replicates_may_reach_the_last_64_bit_seed():
    (axis,) = parse_sweep({"replicates": 3}, base_seed=SEED_LIMIT - 3)
    assert axis.values == (SEED_LIMIT - 3, SEED_LIMIT - 2, SEED_LIMIT - 1)


def test_replicates_past_the_last_64_bit_seed_are_refused_with_the_seeds_they_would_take():
    base = SEED_LIMIT - 2
    assert problems({"replicates": 3}, base_seed=base) == [
        f"'sweep.replicates': the seeds experiment.seed + 0 .. 2 = {base} .. {base + 2} must stay below 2**63 "
        "(results store the seed as a 64-bit integer)"
    ]


def test_zipped_keys_give_a_tuple_per_point_and_one_key_a_value():
    zipped, single = parse_sweep(
        {
            "axes": [
                {
                    "name": "pair",
                    "keys": ["params.mu", "params.a1"],
                    "values": [[1.0, 2.0], [3.0, 4.0]],
                    "labels": ["a", "b"],
                },
                {"name": "M", "key": "params.M", "values": [0.0, 1.0]},
            ]
        }
    )
    assert zipped.values == ((1.0, 2.0), (3.0, 4.0)) and zipped.zipped
    assert single.values == (0.0, 1.0) and not single.zipped


@pytest.mark.parametrize("keys", ["params.mu", ["params.mu"], "ab"])
def test_zipped_keys_are_a_list_of_at_least_two(keys):
    section = {"axes": [{"name": "pair", "keys": keys, "values": [[1.0, 2.0]]}]}
    assert f"'sweep.axes[0].keys': expected a list of at least 2 key paths, got {keys!r}" in problems(section)


@pytest.mark.parametrize("labels", [["a", ""], ["a", 1], [1, "b"]])
def test_labels_are_all_numbers_or_all_non_empty_strings(labels):
    section = {"axes": [{"name": "mu", "key": "params.mu", "values": [1.0, 2.0], "labels": labels}]}
    assert problems(section) == [
        f"'sweep.axes[0].labels': expected all numbers or all non-empty strings, got {labels!r}"
    ]


def test_a_zip_section_gets_the_hint_and_other_unknown_keys_do_not():
    found = problems({"zip": [], "replicates": 2})
    assert len(found) == 1 and found[0].startswith("unknown key 'sweep.zip'") and found[0].endswith(ZIP_HINT)
    (other,) = problems({"zipped": [], "replicates": 2})
    assert other.startswith("unknown key 'sweep.zipped'") and ZIP_HINT not in other


def test_an_axis_and_a_sweep_cannot_be_changed_once_made():
    (axis,) = parse_sweep({"replicates": 2})
    with pytest.raises(dataclasses.FrozenInstanceError):
        axis.name = "other"  # type: ignore[misc]
    assert dataclasses.fields(Sweep) and Sweep.__dataclass_params__.frozen  # type: ignore[attr-defined]
    assert Axis.__dataclass_params__.frozen  # type: ignore[attr-defined]


def test_parse_sweep_raises_every_problem():
    with pytest.raises(ConfigError) as err:
        parse_sweep({"seeds": [-1]})
    assert "'sweep.seeds'" in str(err.value)


@pytest.mark.parametrize("key", ["seed", "seed.value", "name", "scene.kind"])
def test_a_key_under_an_unsweepable_setting_names_the_setting_and_why(key):
    head = key.split(".")[0]
    assert key_problem(key) == f"'{head}' cannot be swept: {UNSWEEPABLE[head]}"
