"""The shipped default is the fourth-order field and sensing (``stepper.space_order = 4``), and it is recorded."""

import pytest

from angio_sweep.api import resolve_scene
from angio_sweep.config.steppers import (
    DEFAULT_SPACE_ORDER,
    PYPDE_SPACE_ORDER,
    PointwiseStepper,
    PyPdeStepper,
    SemiImplicitStepper,
)
from angio_sweep.simulation.simulate import run

SCENES = ["collision", "chemotaxis", "sprouting", "tumour"]
POINTWISE = 2  # M = 0: the sensing order of the pointwise-exact stepper


def test_the_semi_implicit_stepper_defaults_to_fourth_order_and_py_pde_to_second():
    assert DEFAULT_SPACE_ORDER == SemiImplicitStepper().space_order == 4
    assert PYPDE_SPACE_ORDER == PyPdeStepper().space_order == 2  # py-pde's solvers: the studies that use them
    assert PointwiseStepper().space_order == POINTWISE


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("m", [0.0, 1.0])
def test_every_scene_resolves_to_the_default_order_for_both_field_models(scene, m):
    config = resolve_scene(scene, params={"M": m})
    assert config.stepper.name == ("pointwise-exact" if m == 0 else "semi-implicit")
    assert config.stepper.space_order == (POINTWISE if m == 0 else 4)


def test_second_order_stays_selectable():
    config = resolve_scene("tumour", stepper={"name": "auto", "space_order": 2})
    assert config.stepper.space_order == 2


@pytest.mark.parametrize("m", [0.0, 1.0])
def test_a_default_run_records_its_order(m):
    ds = run(
        resolve_scene(
            "tumour",
            grid={"shape": [32, 32]},
            time={"t_end": 0.02},
            params={"M": m},
            output={"field_interval": 0.01, "cell_interval": 0.01},
        )
    )
    assert ds.attrs["status"] == "completed", ds.attrs["failure_reason"]
    order = POINTWISE if m == 0 else 4
    assert ds.attrs["stepper_space_order"] == order
    assert f'"space_order":{order}' in ds.attrs["config_json"].replace(" ", "")
