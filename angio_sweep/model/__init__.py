"""Layer 1 of 9, the bottom: the model's numerics: parameters, cells and their compiled kernels, the
fibronectin PDE class, the solvers and the tracker that couples them.

Imports nothing of the package above it (``config``, ``simulation``, ...): no files, no
configuration objects; every input is a number or an array. Layers, bottom to top:
model -> config -> simulation -> sweep -> api -> analysis -> plotting | bench -> cli
(``pyproject.toml``'s import-linter contract checks it).
"""
