"""Studies of the numerics: work-precision diagrams, stability maps, and resolution suggestions.

A study file (``experiments/wp-*.toml``, ``experiments/stability-map.toml``)
names a scene, the methods to compare and the dt x grid points to run them at.
This package only orchestrates runs (``simulate.run``) and measures them; the
numerics stay in ``model/``.

- ``spec``: study files, loaded and validated into planned, validated runs;
- ``errors``: error measures of a run against a reference run;
- ``workprecision``: runs a work-precision study (resumable), the results table,
  convergence evidence of the reference, fitted orders, ``suggest``;
- ``stability``: runs a stability map and tabulates stable / failed points;
- ``charts``: the PNG charts, from the tables alone;
- ``cli``: ``study_main`` (``angio-sweep study FILE``) and ``suggest_main``
  (``angio-sweep suggest SCENE --tol ...``);
- ``bench``: the benchmark figures (``python -m angio_sweep.studies.bench``).
"""

from .spec import Study, load_study

__all__ = ["Study", "load_study"]
