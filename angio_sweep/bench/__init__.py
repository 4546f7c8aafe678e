"""Benchmarks (figures printed, never asserted): ``python -m angio_sweep.bench`` (one run against py-pde),
``angio-sweep bench-sweep`` (the sweep runner), ``python -m angio_sweep.bench.studies`` (work-precision figures)."""
