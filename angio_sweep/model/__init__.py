"""Numerics of the model: compiled kernels, the py-pde PDE class, solvers and coupling."""
