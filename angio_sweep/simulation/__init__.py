"""Layer 3 of 9: one run: a RunConfig in, a labelled dataset out.

- ``simulate``: ``run(config)`` builds the grid, cells, PDE, solver and tracker and runs them;
- ``dataset``: the layout of a run's dataset (CF-1.10);
- ``inputs``: what a run builds from its configuration (VEGF encoding, seeded streams, initial cells).

Imports ``model`` and ``config``; knows nothing of sweeps or files.
"""
