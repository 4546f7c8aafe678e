"""Layer 6 of 9 (above ``api``): finished runs and sweeps in, labelled datasets out.

- ``metrics``: vessel area, length, branches, fronts, spread... over any sweep dimensions;
- ``claims``: the paper's qualitative claims, measured;
- ``errors``: error measures of a run against a reference run;
- ``workprecision``, ``stability``, ``study_tables``: the tables of work-precision and stability
  studies, and ``suggest``; ``sensitivity``, ``scalars``, ``ensemble``: designs and replicates;
- ``divergence``: how fast nearly identical runs separate; ``costs``: what a folder cost;
  ``thresholds``: an [explore] folder's thresholds with its replicates' band.

Imports the layers below it (``sweep``, ``api``, ...), never ``plotting``, ``bench`` or ``cli``.
"""
