"""Finished runs and sweeps in, labelled datasets out: metrics, the paper's claims, study tables.

- ``metrics``: vessel area, length, branches, fronts, spread... over any sweep dimensions;
- ``claims``: the paper's qualitative claims, measured;
- ``errors``: error measures of a run against a reference run;
- ``workprecision``, ``stability``: the tables of work-precision and stability studies, and ``suggest``.
"""
