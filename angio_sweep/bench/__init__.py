"""Benchmarks (figures printed, never asserted): ``python -m angio_sweep.bench`` (one run against py-pde),
``angio-sweep bench-sweep`` (the sweep runner), ``angio-sweep bench-scale`` (the orchestration),
``angio-sweep bench-startup`` (the command line's start-up), ``python -m angio_sweep.bench.studies``
(work-precision figures). Profiling harnesses on the model's public hooks, each a ``python -m``
module: ``stepping`` (the scene stepped by hand, states saved and restarted), ``phases`` (time per
part of a step), ``guess`` (CG's initial guesses), ``solvers`` (CG variants from one state),
``tolerance`` (what a solver setting costs and changes on a whole run).

Layer 7 of 9, beside ``plotting``: imports ``analysis`` and the layers below it, never ``plotting`` or ``cli``.
"""
