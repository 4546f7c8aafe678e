"""A stepper past its stability limit is detected and recorded as failed; nothing non-finite is written."""

import numpy as np
import pytest

from angio_sweep.api import resolve_scene
from angio_sweep.model.settings import explicit_h_limit
from angio_sweep.simulation.simulate import run


def test_explicit_euler_beyond_its_limit_fails_with_step_and_reason():
    config = resolve_scene(
        "tumour",
        grid={"shape": [256, 256]},
        time={"t_end": 0.2},
        stepper={"name": "pypde", "solver": "euler", "allow_unstable": True},
        output={"field_interval": 0.002},
    )
    ds = run(config)
    assert ds.attrs["status"] == "failed"
    assert 0 < ds.attrs["failure_step"] < 100
    assert ds.attrs["failure_time"] == ds.attrs["failure_step"] * 0.002
    assert "outside" in ds.attrs["failure_reason"] or "non-finite" in ds.attrs["failure_reason"]
    for name, var in ds.data_vars.items():
        if np.issubdtype(var.dtype, np.floating):
            assert np.all(np.isfinite(var.values)), name
    assert ds.sizes["time"] == ds.attrs["failure_step"]  # snapshots up to the last good step


def test_semi_implicit_is_stable_where_explicit_euler_is_not():
    dx = 50 / 256
    assert 0.002 * explicit_h_limit([dx, dx], 1.0, 1.0, 1.0, 10.0) < 1.0  # H = 1 is past the explicit limit
    # second order pinned: its f stays in [0, 1] to 1e-9; the fourth-order term may overshoot by up to 5e-3
    # beside a sharp trail (test_the_default_is_stable_at_the_papers_dt_on_every_scene)
    second = {"name": "semi-implicit", "space_order": 2}
    ds = run(resolve_scene("tumour", grid={"shape": [256, 256]}, time={"t_end": 0.2}, stepper=second))
    assert ds.attrs["status"] == "completed"
    assert float(ds.f_max.max()) <= 1.0 + 1e-9 and float(ds.f_min.min()) >= 0.0


def test_explicit_euler_below_its_limit_is_stable():
    ds = run(
        resolve_scene(
            "tumour", grid={"shape": [64, 64]}, time={"t_end": 0.2}, stepper={"name": "pypde", "solver": "euler"}
        )
    )
    assert ds.attrs["status"] == "completed"


# --- the polarity bound (issue 11): non-physical growth of |q| is a recorded blow-up ----------------

# dt = 0.05 is past the polarity's explicit limit dt < 1 / (M_q q0^2) = 0.01 (docs/model.md 6.4): |q| runs
# 1 -> 6 -> 25 -> 649 -> 1.7e7 -> 1e20 -> 1e59 -> inf, cubically, in eight steps
DIVERGING = dict(
    grid={"shape": [24, 24]}, time={"t_end": 1.0, "dt": 0.05}, output={"field_interval": 0.05, "cell_interval": 0.05}
)


def test_diverging_polarity_fails_when_it_passes_the_bound_long_before_non_finite():
    from angio_sweep.model.coupling import Q_GROWTH

    bounded = run(resolve_scene("tumour", **DIVERGING))
    unbounded = run(resolve_scene("tumour", **DIVERGING, checks={"q_max": float("inf")}))
    assert bounded.attrs["status"] == unbounded.attrs["status"] == "failed"
    assert "non-finite" in unbounded.attrs["failure_reason"]
    reason = bounded.attrs["failure_reason"]
    assert reason.startswith("|q| = ") and "exceeds the bound 1.26e+04 (checks.q_max unset: 1000 x 12.6" in reason
    q_at_failure = float(reason.split()[2])
    assert 1.26e4 < q_at_failure < 1e10  # finite, and caught at the first step past the bound
    assert bounded.attrs["failure_step"] == 4 and unbounded.attrs["failure_step"] == 8
    # the last recorded polarity (step 3) is below the bound: the step that failed is the first past it
    last = float(np.sqrt((bounded.polarity.isel(cell_time=-1) ** 2).sum("axis")).max())
    assert last < Q_GROWTH * 12.61
    explicit = run(resolve_scene("tumour", **DIVERGING, checks={"q_max": 500.0}))
    assert explicit.attrs["failure_reason"].endswith("exceeds checks.q_max = 500")
    assert explicit.attrs["failure_step"] == 3  # |q| = 649 at step 3


def test_the_tumour_scene_stays_far_below_the_bound():
    """64^2, t = 5: |q| stays near q0 = 10 (its fixed point), a thousandth of the bound."""
    from angio_sweep.model.cells import GridGeometry
    from angio_sweep.model.coupling import Q_GROWTH, polarity_scale
    from angio_sweep.simulation.simulate import build_cells

    config = resolve_scene("tumour", grid={"shape": [64, 64]}, time={"t_end": 5.0})
    ds = run(config)
    assert ds.attrs["status"] == "completed"
    largest = float(np.sqrt((ds.polarity**2).sum("axis")).max())
    cells = build_cells(config, GridGeometry.from_bounds(config.grid.domain, config.grid.shape))
    scale = polarity_scale(cells, config.time.steps, config.checks)
    assert 9.0 < largest < 11.0 and largest <= scale  # the derived scale bounds the real run
    assert largest < 1e-3 * Q_GROWTH * scale


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["collision", "chemotaxis", "sprouting", "tumour"])
def test_the_default_is_stable_at_the_papers_dt_on_every_scene(scene):
    """The shipped default (fourth order in space for M = 1), dt = 0.002, 256 x 256 (the default grid), noise on, to t = 6:
    every paper scene completes, with f within 5e-3 of [0, 1] for M = 1 (the semi-implicit step keeps no maximum
    principle: the fourth-order term may overshoot beside a sharp trail) and exactly in [0, 1] for M = 0 (the
    pointwise update)."""
    for m in [0.0, 1.0] if scene == "sprouting" else [1.0]:
        config = resolve_scene(
            scene,
            grid={"shape": [256, 256]},
            time={"t_end": 6.0, "dt": 0.002},
            params={"M": m},
            output={"field_interval": 0.5, "cell_interval": 0.5},
        )
        assert m == 0 or config.stepper.space_order == 4
        ds = run(config)
        assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
        assert ds.attrs["stepper_space_order"] == config.stepper.space_order
        slack = 0.0 if m == 0 else 5e-3
        assert float(ds.f_max.max()) <= 1.0 + slack and float(ds.f_min.min()) >= -slack, (
            scene,
            m,
            float(ds.f_min.min()),
            float(ds.f_max.max()),
        )
