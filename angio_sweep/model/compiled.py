"""How the compiled kernels are compiled: numba's flavours, a second copy of a kernel, when to use threads.

A kernel that should run both serially and on numba's threads is written once, as a
plain function with ``prange`` loops (``*_source``), and compiled twice by
``compiled_as``: with ``jit`` its prange loops are plain loops, with ``jit_threaded``
they are split over the threads. ``threads_for`` picks the copy for one call.
"""

from __future__ import annotations

import types

import numba as nb
from numba import get_num_threads

jit = nb.njit(cache=True, nogil=True, fastmath=False)
# the same source compiled for numba's thread pool: prange loops split statically over
# the threads, so a run is reproducible for a given NUMBA_NUM_THREADS
jit_threaded = nb.njit(cache=True, nogil=True, fastmath=False, parallel=True)
# H is a sum of positive finite terms: reassociation and fast exp are harmless there
jit_fast = nb.njit(cache=True, nogil=True, fastmath=True)
jit_fast_threaded = nb.njit(cache=True, nogil=True, fastmath=True, parallel=True)
# below this many points a pass takes microseconds and waking the thread pool (several
# times a CG iteration) costs more than it saves
THREADED_MIN_POINTS = 16384


def compiled_as(source, name: str, jit, replace=None):
    """``source`` compiled by ``jit`` under its own name (numba's disk cache is keyed by name).

    ``replace`` maps global names to other objects for this copy only (e.g. an
    inlined variant of a callee).
    """
    namespace = source.__globals__ if not replace else {**source.__globals__, **replace}
    fn = types.FunctionType(source.__code__, namespace, name, source.__defaults__)
    fn.__qualname__ = name
    return jit(fn)


def threads_for(threaded: bool, n_points: int) -> int:
    """Threads for a pass over n_points: numba's count when ``threaded`` and the pass is large, else 1 (serial)."""
    return get_num_threads() if threaded and n_points >= THREADED_MIN_POINTS else 1
