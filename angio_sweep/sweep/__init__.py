"""Layer 4 of 9: many runs: planning them, running them resumably, storing and reading them back.

- ``experiment``: an experiment file turned into a planned sweep (``plan``, ``designs``, ``study``, ``explore``);
- ``runner``: the sweep loop (``options``, ``triage``), over ``locks``, ``runlog``, ``backends``,
  ``progress`` and ``estimate``;
- ``atomic``, ``runfile``, ``index``, ``folder``: atomic writes, one netCDF file per run, the run
  index, the folder's manifest and the folder as one dataset; ``status``: what a folder holds;
- ``provenance``: what every result file records about how it was made.

Imports ``model``, ``config`` and ``simulation``.
"""
