"""The Python API: run a named scene with overrides, run an experiment file (a sweep), open its results.

Everything here is importable from the package itself::

    from angio_sweep import run_scene, load_experiment, run_sweep, run_experiment, open_sweep

Layer 5 of 9: above ``sweep``, below ``analysis`` (which may use it to run scenes).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from .config.messages import validate_run_config
from .config.scenes import merge_overrides, scene_defaults
from .config.schema import RunConfig
from .sweep.experiment import Experiment
from .sweep.experiment import load_experiment as _load
from .sweep.options import SweepOptions
from .sweep.plan import points_sweep
from .sweep.progress import run_display

if TYPE_CHECKING:
    import xarray as xr

    from .sweep.experiment import Experiment
    from .sweep.runner import SweepResult

__all__ = [
    "RunConfig",
    "load_experiment",
    "open_sweep",
    "resolve_scene",
    "run_configs",
    "run_experiment",
    "run_scene",
    "run_sweep",
]


def resolve_scene(scene: str, **overrides: Any) -> RunConfig:
    """The validated configuration of a built-in scene with overrides.

    Parameters
    ----------
    scene : str
        A scene name (``angio-sweep scenes``): ``"collision"``, ``"chemotaxis"``,
        ``"sprouting"`` or ``"tumour"``.
    **overrides
        Sections of the configuration as nested dictionaries, merged into the
        scene's defaults, e.g. ``params={"mu": 100.0}``, ``grid={"shape": [64, 64]}``.

    Returns
    -------
    RunConfig
        The fully resolved, validated configuration of one run.

    Raises
    ------
    ConfigError
        If an override names an unknown key or a value of the wrong type or range.

    Examples
    --------
    >>> config = resolve_scene("tumour", params={"mu": 100.0}, grid={"shape": [64, 64]})
    >>> config.params.mu
    100.0
    """
    data = merge_overrides(scene_defaults(scene), overrides)
    return validate_run_config(data, source=f"scene '{scene}'")


def run_scene(
    scene: str,
    progress: bool | TextIO | Callable[[int, int], Any] = False,
    trackers: Sequence[Any] = (),
    **overrides: Any,
) -> xr.Dataset:
    """Run a built-in scene and return its dataset.

    Parameters
    ----------
    scene : str
        A scene name (``angio-sweep scenes``).
    progress : bool, file-like or callable, default False
        ``False``: nothing. ``True``: a tqdm bar on stderr ("compiling" while numba
        compiles, then the step, the simulated time, steps/s and an ETA, all
        without numba's compilation; plain lines every 10 s when stderr is not a
        terminal). A stream: the bar drawn on it. A callable: called as ``progress(step, n_steps)`` every step.
    trackers : sequence of py-pde trackers or tracker names, default ()
        Run after the project's cell tracker, e.g.
        ``[pde.trackers.SteadyStateTracker(interrupts=0.5)]`` or registered
        names such as ``"progress"`` (see ``simulation.pypde_trackers``).
    **overrides
        Sections of the configuration as nested dictionaries, as in
        :func:`resolve_scene`.

    Returns
    -------
    xarray.Dataset
        The run: ``f(time, y, x)``, the VEGF field ``c``, the cells'
        ``position``, ``polarity`` and ``velocity`` over ``(cell_time, cell, axis)``,
        per-snapshot diagnostics, and as attributes the status (``completed`` or
        ``failed`` with its step, time and reason), every resolved parameter and
        the configuration as JSON (``config_json``). See :doc:`/reference/results`.

    Examples
    --------
    >>> ds = run_scene("tumour", params={"mu": 100.0}, grid={"shape": [64, 64]}, time={"t_end": 1.0})
    >>> ds.attrs["status"]
    'completed'
    >>> ds.f.isel(time=-1).plot()  # doctest: +SKIP
    """
    # deferred, start-up: loads numba, py-pde, xarray... (importing this module alone does not)
    from .simulation.simulate import run

    config = resolve_scene(scene, **overrides)
    if progress is False or progress is None:
        return run(config, trackers=trackers)
    if callable(progress) and not hasattr(progress, "write"):
        return run(config, progress=progress, trackers=trackers)

    callback, close = run_display(config, None if progress is True else progress, label=scene)
    try:
        return run(config, progress=callback, trackers=trackers)
    finally:
        close()


def load_experiment(path: str | Path, overrides: Sequence[str] = (), sweeps: Sequence[str] = ()) -> Experiment:
    """Read and validate an experiment file; nothing runs and nothing is written.

    Parameters
    ----------
    path : str or pathlib.Path
        A TOML experiment file (:doc:`/reference/experiment-files`).
    overrides, sweeps : sequence of str, optional
        As ``--set KEY=VALUE`` and ``--sweep KEY=V1,V2,...`` on the command
        line: keys changed and axes added before validation.

    Returns
    -------
    Experiment
        The file's text, name, scene and its sweep expanded into validated runs
        (``experiment.runs`` is the list of their :class:`RunConfig`).

    Raises
    ------
    ConfigError
        Every problem of the file at once, each naming the file and the key.

    Examples
    --------
    >>> experiment = load_experiment("docs/examples/first-sweep.toml")
    >>> len(experiment.runs)
    24
    """

    return _load(path, list(overrides), list(sweeps))


def run_sweep(path: str | Path, out_dir: str | Path | None = None, **options: Any) -> SweepResult:
    """Run (or resume) an experiment file's sweep.

    Complete results are kept, so calling it again finishes a stopped sweep.

    Parameters
    ----------
    path : str or pathlib.Path
        A TOML experiment file.
    out_dir : str or pathlib.Path, optional
        The results folder; default ``results/<experiment name>/``.
    **options
        The fields of ``angio_sweep.sweep.runner.SweepOptions``, among them
        ``mode`` (``"auto"``, ``"serial"``, ``"local"`` for local dask processes,
        ``"scheduler"``), ``workers`` (local dask workers), ``scheduler`` (a dask
        scheduler address), ``threads`` (numba threads a run), ``retry_failed``,
        ``overwrite``, ``verify`` (read every existing result back whole first), ``quiet``, ``dashboard``.

    Returns
    -------
    SweepResult
        ``folder`` (the results folder) and ``outcomes``: one per run, with its
        ``run_id``, ``path``, ``status`` (``completed``, ``failed``, ``error``),
        ``wall_time``, ``failure_reason`` and whether an existing result was kept
        (``skipped``); ``failed`` lists the runs that did not complete.

    Examples
    --------
    >>> result = run_sweep("docs/examples/first-sweep.toml", mode="serial", quiet=True)  # doctest: +SKIP
    >>> [o.status for o in result.failed]  # doctest: +SKIP
    []
    """
    # deferred, start-up: loads xarray (importing this module alone does not)
    from .sweep.runner import SweepOptions

    # deferred, start-up: loads xarray (importing this module alone does not)
    from .sweep.runner import run_sweep as _run

    return _run(load_experiment(path), SweepOptions(out_dir=Path(out_dir) if out_dir is not None else None, **options))


def run_experiment(
    path: str | Path, out_dir: str | Path | None = None, overwrite: bool = False, **options: Any
) -> list[Path]:
    """Run an experiment file quietly and return its result files in sweep order.

    Parameters
    ----------
    path : str or pathlib.Path
        A TOML experiment file.
    out_dir : str or pathlib.Path, optional
        The results folder; default ``results/<experiment name>/``.
    overwrite : bool, default False
        Compute every run again, even those with a complete result.
    **options
        As in :func:`run_sweep`.

    Returns
    -------
    list of pathlib.Path
        One netCDF file per run, in the order of the sweep; the files of failed
        runs are included (their ``status`` attribute says ``failed``).

    Examples
    --------
    >>> paths = run_experiment("experiments/quick.toml", out_dir="results/mine")  # doctest: +SKIP
    """
    result = run_sweep(path, out_dir=out_dir, overwrite=overwrite, **{"quiet": True, **options})
    order = {o.run_id: o for o in result.outcomes}
    experiment = load_experiment(path)
    return [order[r.run_id].path for r in experiment.sweep.runs if order[r.run_id].status != "error"]


def run_configs(
    configs: Sequence[RunConfig],
    out_dir: str | Path,
    name: str = "runs",
    labels: Sequence[str] | None = None,
    **options: Any,
) -> list[xr.Dataset]:
    """Run configurations built in Python through the sweep runner; their datasets, in order.

    The runs are a points design (dimension ``run``) in ``out_dir``, with what
    every sweep has: one file per run, written atomically, the run index, the
    log and locks, so a complete run is read back, not computed again, and two
    callers never compute the same run at once. The benchmarks and the claims'
    scenes run this way.

    Parameters
    ----------
    configs : sequence of RunConfig
        The runs (e.g. from :func:`resolve_scene`).
    out_dir : str or pathlib.Path
        The results folder.
    name : str, default "runs"
        The sweep's name in its manifest and log.
    labels : sequence of str, optional
        A description of each run, for the progress lines.
    **options
        As in :func:`run_sweep`; ``mode`` defaults to ``"serial"`` (in this
        process) and ``quiet`` to True.

    Returns
    -------
    list of xarray.Dataset
        Each run's file loaded into memory (a failed run's ``status`` attribute
        says ``failed``).

    Raises
    ------
    RuntimeError
        If a run could not be computed or written (status ``error``).
    """
    # deferred, start-up: loads xarray (importing this module alone does not)
    from .sweep.runfile import read_run

    # deferred, start-up: loads xarray (importing this module alone does not)
    from .sweep.runner import run_sweep as _run

    out_dir = Path(out_dir)
    labels = list(labels) if labels is not None else [f"run {i}" for i in range(len(configs))]
    sweep = points_sweep("run", [(c, {}, label, None) for c, label in zip(configs, labels, strict=True)])
    scene = configs[0].scene if configs else ""
    text = f"# {len(configs)} runs built in Python (angio_sweep.run_configs): no experiment file\n"
    experiment = Experiment(out_dir / f"{name}.toml", text, name, "", scene, sweep)
    result = _run(experiment, SweepOptions(out_dir=out_dir, **{"mode": "serial", "quiet": True, **options}))
    by_id = {o.run_id: o for o in result.outcomes}
    errors = [o for o in result.outcomes if o.status == "error"]
    if errors:
        raise RuntimeError(f"{name}: {len(errors)} runs not computed, e.g. {errors[0].failure_reason}")
    return [read_run(by_id[planned.run_id].path) for planned in sweep.runs]


def open_sweep(
    target: str | Path, out_dir: str | Path | None = None, *, overrides: Sequence[str] = (), sweeps: Sequence[str] = ()
) -> xr.Dataset:
    """A whole sweep as one lazily loaded (dask) dataset over the sweep's dimensions.

    Parameters
    ----------
    target : str or pathlib.Path
        A results folder (its ``sweep.json`` says what is in it), that
        ``sweep.json`` itself, or an experiment file (then its results folder:
        ``out_dir``, else ``results/<experiment name>/``).
    out_dir : str or pathlib.Path, optional
        The results folder of an experiment file given as ``target``.
    overrides, sweeps : sequence of str, optional
        With an experiment file: the ``--set`` and ``--sweep`` items of the
        invocation to open (``["params.mu=5"]``, ``["params.M=0,1"]``), whose
        results have a folder of their own, ``results/<name>+<overrides>/``.

    Returns
    -------
    xarray.Dataset
        Dimensions: the sweep axes (e.g. ``mu``, ``M``, ``vegf``, ``seed``; a
        sampling design or a search has ``sample`` or ``probe``), then each run's
        own (``time``, ``y``, ``x``, ``cell_time``, ``cell``, ``axis``). The
        per-run variables ``status`` (``completed``, ``failed``, ``missing``),
        ``failure_reason``, ``failure_step``, ``wall_time`` and ``run_id`` span
        the sweep axes; the data of failed and missing runs is NaN (-1 for
        integer variables). Every variable keeps its attributes (``long_name``,
        ``units``); the sweep coordinates carry a ``long_name``.

    Notes
    -----
    Which runs are complete is read from the run index (``index.jsonl``) where
    it matches the files' size and modification time, else from the files'
    attributes; the data is read only when computed, so opening costs about the
    same for 50 or 5,000 runs. The data is checksummed: a damaged file raises
    when its data is read instead of giving wrong numbers
    (``angio-sweep status`` names corrupt files, ``angio-sweep run`` computes
    them again).

    Examples
    --------
    >>> sweep = open_sweep("results/first-sweep")  # doctest: +SKIP
    >>> multirun = open_sweep("experiments/quick.toml", sweeps=["params.mu=1,10,100"])  # doctest: +SKIP
    >>> sweep.f.sel(vegf="tumour", seed=0).isel(time=-1).plot(col="mu", row="M")  # doctest: +SKIP
    """
    # deferred, start-up: loads xarray (importing this module alone does not)
    from .sweep.folder import MANIFEST, build_manifest, open_sweep_folder, read_manifest

    target = Path(target)
    if target.is_file() and target.suffix == ".toml":
        experiment = load_experiment(target, list(overrides), list(sweeps))
        return open_sweep_folder(experiment.output_dir(out_dir), build_manifest(experiment))
    folder = target.parent if target.name == MANIFEST else target
    return open_sweep_folder(folder, read_manifest(folder))
