"""A sampling design's limits, to the value: the most samples, the sizes of Morris and Sobol designs, the
seed's range, Saltelli's power of 2, the ranges' defaults, and the samples a run cannot take."""

from __future__ import annotations

import pytest
from conftest import experiment_text

from angio_sweep.config.errors import ConfigError
from angio_sweep.model.params import PARAMS
from angio_sweep.sweep import designs
from angio_sweep.sweep.experiment import load_experiment


def section(kind="lhs", samples=4, n_ranges=1, **extra) -> dict:
    keys = ["params.a1", "params.mu", "vegf.slope"][:n_ranges]
    ranges = [{"key": key, "bounds": [1.0, 2.0]} for key in keys]
    return {"design": kind, "samples": samples, "ranges": ranges, **extra}


def refused(section: dict) -> str:
    with pytest.raises(ConfigError) as err:
        designs.parse_design(section)
    return str(err.value)


def test_the_most_samples_a_design_may_give():
    assert designs.MAX_SAMPLES == 100_000
    assert designs.parse_design(section("lhs", 100_000))["samples"] == 100_000
    assert "'sweep': expected at most 100000 samples, got 100001" in refused(section("lhs", 100_001))


@pytest.mark.parametrize(
    ("kind", "samples", "n_ranges", "size"),
    [("morris", 33_333, 2, 99_999), ("morris", 33_334, 2, 100_002), ("sobol", 16_384, 2, 65_536)],
)
def test_a_designs_size_counts_its_runs_not_its_samples(kind, samples, n_ranges, size):
    """Morris: samples x (k + 1) runs (a trajectory); Sobol with first-order indices: samples x (k + 2)."""
    design = section(kind, samples, n_ranges)
    if size > designs.MAX_SAMPLES:
        assert f"expected at most 100000 samples, got {size}" in refused(design)
    else:
        assert designs.parse_design(design)["samples"] == samples
    assert designs._size(kind, samples, n_ranges) == size


def test_a_sobol_design_too_large_is_refused_with_its_size():
    assert "expected at most 100000 samples, got 131072" in refused(section("sobol", 32_768, 2))


def test_a_sobol_design_samples_first_order_indices_only():
    """calc_second_order=False: samples x (k + 2) rows, not samples x (2k + 2)."""
    design = designs.parse_design(section("sobol", 8, 2))
    assert designs.sample(design).shape == (8 * 4, 2)


@pytest.mark.parametrize("seed", [0, 2**32 - 1])
def test_the_seeds_range_is_inclusive_at_0_and_below_2_to_the_32(seed):
    assert designs.parse_design(section(seed=seed))["seed"] == seed


@pytest.mark.parametrize("seed", [-1, 2**32, 1.0, True])
def test_a_seed_outside_its_range_is_refused(seed):
    assert f"'sweep.seed': expected an integer in [0, 2**32), got {seed!r}" in refused(section(seed=seed))


@pytest.mark.parametrize(("samples", "ok"), [(1, True), (2, True), (6, False), (8, True), (12, False)])
def test_a_sobol_design_takes_a_power_of_2(samples, ok):
    if ok:
        assert designs.parse_design(section("sobol", samples))["samples"] == samples
    else:
        assert f'Saltelli\'s scheme wants a power of 2 for design = "sobol", got {samples}' in refused(
            section("sobol", samples)
        )


@pytest.mark.parametrize("ranges", [[], "params.mu", None])
def test_a_design_needs_a_list_of_ranges(ranges):
    design = {**section(), "ranges": ranges}
    if ranges is None:
        del design["ranges"]
    assert "'sweep.ranges': expected at least one [[sweep.ranges]] table" in refused(design)


def test_default_bounds_come_from_the_parameter_table_for_params_only():
    assert designs.default_bounds("params.mu") == PARAMS["mu"].sample_range
    assert designs.default_bounds("cells.mu") is None
    assert designs.default_bounds("params.mu.x") is None
    assert designs.default_bounds("params.nothing") is None
    assert designs.default_bounds("mu") is None


def test_samples_a_run_cannot_take_are_counted_and_the_first_one_shown(tmp_path):
    """Every sample is validated (none is skipped after the first bad one), and the message shows the
    first bad sample's values to 6 decimals."""
    ranges = [{"key": "time.t_end", "bounds": [-1.0, 1.0]}]
    text = (
        '[sweep]\ndesign = "lhs"\nsamples = 8\nseed = 3\n[[sweep.ranges]]\nkey = "time.t_end"\nbounds = [-1.0, 1.0]\n'
    )
    path = tmp_path / "bad.toml"
    path.write_text(experiment_text("bad", field_interval=None, cell_interval=None, extra=text))
    with pytest.raises(ConfigError) as err:
        load_experiment(path)
    design = designs.parse_design({"design": "lhs", "samples": 8, "seed": 3, "ranges": ranges})
    t_end = designs.values(design, designs.sample(design))[:, 0]
    message = str(err.value)
    assert f"{path}: 8 problems:" in message  # every sample validated, none skipped after the first bad one
    for i, value in enumerate(t_end):
        assert f"(in 1 of 8 samples, e.g. sample {i}: {{'t_end': {round(float(value), 6)!r}}}" in message
