"""py-pde's own trackers beside the cell tracker: ``run_scene(..., trackers=[...])`` and ``[trackers]`` in a file.

    [trackers]                          # py-pde's registered trackers, by name
    progress = { interval = 1.0 }       # every key but interval goes to the tracker's constructor
    steady_state = { interval = 0.5, atol = 1e-6 }
    plot = { interval = 5.0, title = "f and H" }

A tracker sees the state py-pde steps, the field collection [f, H], at its own
``interval`` (model time units). The project's cell tracker stays first: at
each of its times it advances the cells and writes H^{n+1} into the state, and
its blow-up checks are unchanged; trackers after it see f^n with H^{n+1}. py-pde
calls every tracker once more at the end time (the cell tracker then only
records). A tracker that stops the run (``steady_state``, or any raising
``StopIteration`` / ``pde.trackers.FinishedSimulation``) makes it a failed run
that says which tracker stopped it and when: a result shorter than its
configuration asks for is not "completed". The trackers are how a run is
watched, not what it computes: they are not part of the run id (a stopping
tracker is recorded in the result's ``pypde_trackers`` and its failure reason).
"""

from __future__ import annotations

import dataclasses
import math

from ..config.errors import did_you_mean

INTERVAL = "interval"


@dataclasses.dataclass(frozen=True)
class TrackerSpec:
    """A py-pde tracker by its registered name, its interval and the other arguments of its constructor."""

    name: str
    interval: float
    options: tuple = ()  # (key, value) pairs

    def build(self):
        # deferred, start-up: loads py-pde, scipy and tqdm (importing this module alone does not)
        from pde.trackers.base import TrackerBase

        return TrackerBase.from_data(self.name, interrupts=self.interval, **dict(self.options))

    def text(self) -> str:
        more = "".join(f", {k} = {v!r}" for k, v in self.options)
        return f"{self.name} (interval {self.interval:g}{more})"


def registered() -> list[str]:
    # deferred, start-up: loads py-pde, scipy and tqdm (importing this module alone does not)
    from pde.trackers.base import TrackerBase

    return sorted(TrackerBase._subclasses)


def parse_trackers(section) -> tuple[tuple[TrackerSpec, ...], list[str]]:
    """(specs, problems) of a ``[trackers]`` table: each key a registered py-pde tracker, each value a table
    with a positive ``interval`` and the tracker's own arguments (checked by building it once)."""

    if not isinstance(section, dict):
        return (), [f"'trackers': expected a table of py-pde trackers, got {type(section).__name__}"]
    names = registered()
    specs, problems = [], []
    for name, value in section.items():
        where = f"'trackers.{name}'"
        where_interval = f"'trackers.{name}.{INTERVAL}'"
        if name not in names:
            problems.append(
                f"{where}: not a py-pde tracker{did_you_mean(name, names)}; py-pde's registered "
                f"trackers: {', '.join(names)}"
            )
            continue
        if not isinstance(value, dict):
            problems.append(f"{where}: expected a table such as {{ {INTERVAL} = 1.0 }}, got {value!r}")
            continue
        interval = value.get(INTERVAL, 1.0)
        if (
            isinstance(interval, bool)
            or not isinstance(interval, (int, float))
            or not math.isfinite(interval)
            or interval <= 0
        ):
            problems.append(f"{where_interval}: expected a positive number of time units, got {interval!r}")
            continue
        spec = TrackerSpec(name, float(interval), tuple(sorted((k, v) for k, v in value.items() if k != INTERVAL)))
        try:
            spec.build()
        except (TypeError, ValueError) as err:
            problems.append(f"{where}: py-pde's '{name}' tracker does not take these arguments: {err}")
            continue
        specs.append(spec)
    return tuple(specs), problems


def as_trackers(trackers) -> list:
    """py-pde tracker objects from ``trackers``: TrackerBase instances, registered names, or ``TrackerSpec``s."""
    # deferred, start-up: loads py-pde, scipy and tqdm (importing this module alone does not)
    from pde.trackers.base import TrackerBase

    out = []
    for tracker in trackers or ():
        out.append(tracker.build() if isinstance(tracker, TrackerSpec) else TrackerBase.from_data(tracker))
    return out
