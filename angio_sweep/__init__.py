"""angio-sweep: simulate and sweep a multicellular model of angiogenesis on py-pde."""

__version__ = "0.1.0"

from .api import load_experiment, run_experiment, run_scene  # noqa: E402

__all__ = ["__version__", "load_experiment", "run_experiment", "run_scene"]
