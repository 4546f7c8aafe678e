"""angio-sweep: simulate and sweep a multicellular model of angiogenesis on py-pde."""

from ._version import __version__

_API = ("RunConfig", "load_experiment", "open_sweep", "run_configs", "run_experiment", "run_scene", "run_sweep")
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    """The Python API (``api``), imported on first use: ``import angio_sweep`` alone stays cheap (start-up time)."""
    if name in _API:
        # deferred, start-up: `import angio_sweep` stays cheap; the API loads pydantic
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'angio_sweep' has no attribute {name!r}")
