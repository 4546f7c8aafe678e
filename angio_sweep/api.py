"""The Python API: run a named scene with overrides, run an experiment file (a sweep), open its results.

Layer 5 of 8: above ``sweep``, below ``analysis`` (which may use it to run scenes)."""

from __future__ import annotations

from pathlib import Path

from .config.messages import validate_run_config
from .config.scenes import merge_overrides, scene_defaults
from .config.schema import RunConfig


def resolve_scene(scene: str, **overrides) -> RunConfig:
    """The RunConfig of ``scene`` with nested ``overrides`` (e.g. params={"mu": 100})."""
    data = merge_overrides(scene_defaults(scene), overrides)
    return validate_run_config(data, source=f"scene '{scene}'")


def run_scene(scene: str, progress=False, **overrides):
    """Run a built-in scene and return its dataset, e.g. ``run_scene("tumour", params={"mu": 1})``.

    ``progress``: False (nothing), True (a tqdm bar on stderr: 'compiling' until the
    first step, then step, simulated time t = 3.2/30, steps/s and ETA; plain lines
    every 10 s when stderr is not a terminal), a stream to draw it on, or a callable
    ``progress(step, n_steps)`` called every step.
    """
    from .simulation.simulate import run

    config = resolve_scene(scene, **overrides)
    if progress is False or progress is None:
        return run(config)
    if callable(progress) and not hasattr(progress, "write"):
        return run(config, progress=progress)
    from .sweep.progress import run_display

    callback, close = run_display(config, None if progress is True else progress, label=scene)
    try:
        return run(config, progress=callback)
    finally:
        close()


def load_experiment(path):
    """Read and validate an experiment file (see ``experiment.load_experiment``); nothing runs."""
    from .sweep.experiment import load_experiment as _load

    return _load(path)


def run_sweep(path, out_dir=None, **options):
    """Run (or resume) an experiment file's sweep; ``options`` as ``execute.SweepOptions``
    (mode="auto" | "serial" | "local" | "scheduler", workers, scheduler, retry_failed, overwrite, quiet, ...)."""
    from .sweep.runner import SweepOptions
    from .sweep.runner import run_sweep as _run

    return _run(load_experiment(path), SweepOptions(out_dir=out_dir, **options))


def run_experiment(path, out_dir=None, overwrite=False, **options) -> list[Path]:
    """Run an experiment file and return its result files in sweep order (failed runs' files included)."""
    result = run_sweep(path, out_dir=out_dir, overwrite=overwrite, **{"quiet": True, **options})
    order = {o.run_id: o for o in result.outcomes}
    experiment = load_experiment(path)
    return [order[r.run_id].path for r in experiment.sweep.runs if order[r.run_id].status != "error"]


def open_sweep(target, out_dir=None):
    """A whole sweep as one lazily loaded (dask) ``xarray.Dataset`` over the sweep's dimensions.

    ``target`` is a results folder (its ``sweep.json`` says what is in it) or an
    experiment file (then its output folder, ``out_dir`` or results/<name>/).
    Dimensions: the sweep axes (e.g. mu, M, vegf, seed), then each run's own
    (time, x, y, cell_time, cell, axis). The per-run variables ``status``
    (completed / failed / missing), ``failure_reason``, ``failure_step``,
    ``wall_time`` and ``run_id`` span the sweep axes; the data of failed and
    missing runs is NaN (-1 for integer variables), so the combination has no holes.

    Every variable keeps its attributes (long_name, units, axis: the run files'
    CF-1.10 layout, see ``model.dataset``); the sweep coordinates carry a
    long_name (a parameter's description from ``model.params``, "VEGF profile",
    "random seed", ...) and units. Which runs count as completed is read from
    the run index (``index.jsonl``, where it matches the files' size and mtime)
    or else from the files' attributes (cheap); runs of one layout are not even
    opened until their data is computed (``folder.open_sweep_folder``), so
    opening costs about the same at 50 or 5,000 runs. Their data is checksummed, so a damaged file
    raises when its data is read instead of giving wrong numbers:
    ``angio-sweep status`` reads every file and names the corrupt ones, and
    ``angio-sweep run`` computes them again.
    """
    from .sweep.folder import MANIFEST, build_manifest, open_sweep_folder, read_manifest

    target = Path(target)
    if target.is_file() and target.suffix == ".toml":
        experiment = load_experiment(target)
        return open_sweep_folder(experiment.output_dir(out_dir), build_manifest(experiment))
    folder = target.parent if target.name == MANIFEST else target
    return open_sweep_folder(folder, read_manifest(folder))
