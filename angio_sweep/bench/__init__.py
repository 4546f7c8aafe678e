"""Benchmarks (figures printed, never asserted): ``python -m angio_sweep.bench`` (one run against py-pde),
``angio-sweep bench-sweep`` (the sweep runner), ``angio-sweep bench-scale`` (the orchestration),
``python -m angio_sweep.bench.studies`` (work-precision figures).

Layer 7 of 8, beside ``plotting``: imports ``analysis`` and the layers below it, never ``plotting`` or ``cli``.
"""
