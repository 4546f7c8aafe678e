"""Shared fixtures: seeded generators, figures closed after each test; the ``threads`` marker."""

import numpy as np
import pytest


def pytest_collection_modifyitems(config, items):
    """Skip ``threads`` tests where numba has one thread: there is no threaded path to compare."""
    import numba

    if numba.config.NUMBA_NUM_THREADS >= 2:
        return
    skip = pytest.mark.skip(reason="one numba thread (NUMBA_NUM_THREADS=1): no threaded path to compare")
    for item in items:
        if "threads" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import sys

    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")
