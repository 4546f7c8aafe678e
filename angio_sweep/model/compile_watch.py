"""How long numba compiles: a listener on numba's compiler lock, and clocks that stand still meanwhile.

The kernels compile lazily, each on its first call with a new signature (a
grid's first multigrid cycle, the threaded copy of a pass once the support of
H grows past ``compiled.THREADED_MIN_POINTS``...), so compilation happens
inside a run's steps, not only before them. Numba holds its global compiler
lock while it compiles a function or loads it from its on-disk cache, and
announces taking and releasing it as ``numba:compiler_lock`` events
(``numba.core.event``); ``CompileWatch`` adds up the time between the
outermost pair. A clock minus that time (``compute_wall``, ``compute_cpu``)
measures the stepping alone, wherever numba compiles: the run clocks, the
progress display and the cost probes read it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from numba.core import event

COMPILER_LOCK = "numba:compiler_lock"
ANNOUNCE_AFTER = 0.25  # seconds: a compilation shorter than this is not worth a "compiling" on the screen


class CompileWatch(event.Listener):
    """Seconds numba spends compiling (or loading compiled code) while the watch is installed (``with``).

    ``on_start()`` is called when numba has been compiling for ``announce_after``
    seconds (not for the nested compilations of the callees, nor for the many
    loads from the cache that take milliseconds), from a timer thread; at once,
    in the compiling thread, with ``announce_after = 0``. ``wall`` and ``cpu``
    are the clocks it reads (injectable for tests).
    """

    def __init__(
        self,
        on_start: Callable[[], None] | None = None,
        wall=time.perf_counter,
        cpu=time.process_time,
        announce_after: float = ANNOUNCE_AFTER,
    ):
        self.on_start_callback = on_start
        self.announce_after = announce_after
        self.wall, self.cpu = wall, cpu
        self.depth = 0
        self.count = 0  # outermost compilations seen
        self._wall_total = self._cpu_total = 0.0
        self._wall_start = self._cpu_start = 0.0
        self._lock = threading.Lock()
        self._installed = 0

    # -- numba's events

    def on_start(self, ev) -> None:
        with self._lock:
            self.depth += 1
            if self.depth > 1:
                return
            self._wall_start, self._cpu_start = self.wall(), self.cpu()
            self.count += 1
            count = self.count
        if self.on_start_callback is None:
            return
        if self.announce_after <= 0:
            self.on_start_callback()
            return
        timer = threading.Timer(self.announce_after, self._announce, args=(count,))
        timer.daemon = True
        timer.start()

    def _announce(self, count: int) -> None:
        if self.depth and self.count == count:  # the same compilation, still going
            self.on_start_callback()

    def on_end(self, ev) -> None:
        with self._lock:
            if self.depth == 0:  # installed while numba compiled: its start was not seen
                return
            self.depth -= 1
            if self.depth == 0:
                self._wall_total += self.wall() - self._wall_start
                self._cpu_total += self.cpu() - self._cpu_start

    # -- readings

    @property
    def compiling(self) -> bool:
        return self.depth > 0

    def seconds(self) -> float:
        """Wall-clock seconds of compilation so far (one in progress included)."""
        with self._lock:
            return self._wall_total + (self.wall() - self._wall_start if self.depth else 0.0)

    def cpu_seconds(self) -> float:
        """Process CPU seconds of compilation so far (one in progress included)."""
        with self._lock:
            return self._cpu_total + (self.cpu() - self._cpu_start if self.depth else 0.0)

    def compute_wall(self) -> float:
        """The wall clock less the compilation: differences of two readings are compute time."""
        return self.wall() - self.seconds()

    def compute_cpu(self) -> float:
        """Process CPU time less the compilation's."""
        return self.cpu() - self.cpu_seconds()

    # -- installing

    def __enter__(self) -> CompileWatch:
        if self._installed == 0:
            event.register(COMPILER_LOCK, self)
        self._installed += 1
        return self

    def __exit__(self, *exc) -> None:
        self._installed -= 1
        if self._installed == 0:
            event.unregister(COMPILER_LOCK, self)
