"""angio-sweep: simulate and sweep a multicellular model of angiogenesis on py-pde."""

__version__ = "0.6.0"

from .api import RunConfig, load_experiment, open_sweep, run_experiment, run_scene, run_sweep  # noqa: E402

__all__ = ["__version__", "RunConfig", "load_experiment", "open_sweep", "run_experiment", "run_scene", "run_sweep"]
