"""The Python API: run a named scene with overrides, or an experiment file."""

from __future__ import annotations

from .config import RunConfig, validate_run_config
from .scenes import merge_overrides, scene_defaults


def resolve_scene(scene: str, **overrides) -> RunConfig:
    """The RunConfig of ``scene`` with nested ``overrides`` (e.g. params={"mu": 100})."""
    data = merge_overrides(scene_defaults(scene), overrides)
    return validate_run_config(data, source=f"scene '{scene}'")


def run_scene(scene: str, **overrides):
    """Run a built-in scene and return its dataset, e.g. ``run_scene("tumour", params={"mu": 1})``."""
    from .simulate import run

    return run(resolve_scene(scene, **overrides))


def load_experiment(path):
    from .experiment import load_experiment as _load

    return _load(path)


def run_experiment(path, out_dir=None, overwrite=False):
    """Run an experiment file; return its result files (see ``experiment.run_experiment_file``)."""
    from .experiment import run_experiment_file

    return run_experiment_file(path, out_dir=out_dir, overwrite=overwrite)
