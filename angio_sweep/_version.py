"""The package's version, in a module of its own: any layer reads it without importing the package's API.

``pyproject.toml`` takes the distribution's version from here (one place).
"""

__version__ = "0.6.0"
