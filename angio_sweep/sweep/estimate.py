"""What a sweep will cost: seconds per step from earlier results in the folder, else from short timing runs.

A cost class is everything that sets the cost of a step: the stepper with all
its settings (method, py-pde solver and backend, substeps, preconditioner...),
the grid, the time step, the number of cells, M = 0 or not, and whether H is
saved (``cost_class``); a study's points differ in exactly these, so each
point is timed at its own grid, dt, substeps, method and backend. The timing
runs leave numba's compilation out (``CompileWatch``: it compiles lazily within
the first steps too, 0.2 s per step then against 1 ms after), skip their first
``WARMUP_STEPS`` steps (caches warming up), then time every step for at least
``PROBE_STEPS`` steps and ``PROBE_SECONDS`` of CPU, never past the run's end.
Later steps cost more than early ones because cells spread and the support of H
grows (256 x 256: 3.7 ms per step as drawn, 9-20 ms with the cells apart, on a
loaded machine), so a second timing run starts with the cells spread apart on a
lattice (``spread_config``) and the estimate moves from the first cost to the
second like sqrt(t / T_SPREAD) (``Probe.seconds``). ``plan`` shows the spread
cost for the whole run as an upper figure. The spread probe is left out where
it cannot matter: py-pde's solvers step the whole grid whatever the support,
and runs shorter than ``T_SPREAD / 10`` spread little.

``angio-sweep bench-estimate`` prints the estimate of each shipped study and
sweep beside the CPU time its runs took.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .progress import format_duration
from .runfile import RUN_SUFFIX, read_status

PROBE_STEPS = 100


def cost_class(config) -> tuple:
    """Runs of a class cost about the same per step: the same stepper and settings, grid, dt, cells, M = 0 or not."""
    stepper = json.dumps(config.stepper.model_dump(mode="json"), sort_keys=True)
    return (
        stepper,
        tuple(config.grid.shape),
        float(config.time.dt),
        config.cells.count,
        float(config.params.M) == 0.0,
        "H" in config.output.fields,
    )


_DEFAULTS = {}  # stepper name -> its default settings (not repeated in a class's text)


def class_text(key: tuple) -> str:
    stepper, shape, dt, cells, ode, save_h = key
    settings = json.loads(stepper)
    name = settings.pop("name")
    if name not in _DEFAULTS:
        # deferred, start-up: loads pydantic (importing this module alone does not)
        import pydantic

        # deferred, start-up: loads pydantic (importing this module alone does not)
        from ..config.schema import StepperConfig

        with contextlib.suppress(Exception):  # a stepper whose settings have no defaults: all shown
            _DEFAULTS[name] = (
                pydantic.TypeAdapter(StepperConfig).validate_python({"name": name}).model_dump(mode="json")
            )
    defaults = _DEFAULTS.get(name, {})
    if "solver" in settings:
        name = f"{name} {settings.pop('solver')}"
    changed = ", ".join(f"{k} {v}" for k, v in settings.items() if defaults.get(k) != v or k == "substeps")
    return (
        f"{name}{f' ({changed})' if changed else ''}, {' x '.join(map(str, shape))} grid, dt {dt:g}, "
        f"{cells} cells" + (", M = 0" if ode else "") + (", H saved" if save_h else "")
    )


def per_step_by_class(statuses) -> dict[tuple, list[float]]:
    """Seconds per step of the completed runs among ``statuses`` (run-file status attributes), by cost class."""
    # deferred, start-up: loads pydantic (importing this module alone does not)
    from ..config.schema import RunConfig

    out: dict[tuple, list[float]] = {}
    for status in statuses:
        if not status or status.get("status") != "completed" or not status.get("steps_taken"):
            continue
        try:
            config = RunConfig.model_validate_json(status["config_json"])
        except Exception:  # noqa: BLE001 - a file of another version: no estimate from it
            continue
        # the stepping's CPU time (no set-up, no compilation), as the probes measure; older files: wall time
        seconds = float(status.get("compute_cpu_time", status["wall_time"]))
        out.setdefault(cost_class(config), []).append(seconds / int(status["steps_taken"]))
    return out


def _per_step_from_results(folder: Path) -> dict[tuple, list[float]]:
    """Seconds per step of earlier completed runs in ``folder``, by cost class."""
    return per_step_by_class(read_status(path) for path in Path(folder).glob(f"*{RUN_SUFFIX}"))


WARMUP_STEPS = 5  # never timed: caches warm up (the compilation within them is left out anyway)
PROBE_SECONDS = 0.3  # of CPU, after the first PROBE_STEPS: 100 steps of a small grid are 0.01-0.1 s, noise
PROBE_MAX_STEPS = 2000


def support_bound(config) -> float:
    """Grid points within the cut-off radius of some cell when no two cells' discs overlap (capped by the grid).

    The cost of a step follows the support of H; cells start clustered (their discs
    overlap) and spread, so the support grows toward this bound. In d dimensions a
    cell's disc is the d-ball of that radius: 2 r, pi r^2, 4/3 pi r^3.
    """
    # deferred, start-up: loads pydantic (importing this module alone does not)
    from ..config.steppers import h_tol_of

    # deferred, start-up: loads numba and scipy (importing this module alone does not)
    from ..model.cells import h_cutoff_radius

    radius = h_cutoff_radius(float(config.params.a5), config.cells.count, h_tol_of(config.stepper))
    shape = [int(n) for n in config.grid.shape]
    cell_volume = math.prod((hi - lo) / n for (lo, hi), n in zip(config.grid.domain, shape))
    dim = len(shape)
    ball = math.pi ** (dim / 2) / math.gamma(dim / 2 + 1) * radius**dim
    return min(float(math.prod(shape)), config.cells.count * ball / cell_volume)


@dataclass
class Probe:
    """A short timing run: seconds per step over its window and the support of H at its ends; with
    ``spread_per_step`` the same from a second one whose cells start apart (the state cells spread to)."""

    per_step: float
    steps: int
    n_support_start: float
    n_support_end: float
    bound: float
    spread_per_step: float = math.nan
    spread_support: float = math.nan

    def seconds(self, n_steps: int, dt: float | None = None) -> float:
        """Compute time of ``n_steps`` steps of ``dt``.

        Without a spread probe (or ``dt``): the probe's cost per step. With one: the cost per
        step moves from the clustered start's to the spread state's as ``g(t) = sqrt(t / T_SPREAD)``
        (capped at 1), i.e. by the mean of g over the run. Calibrated on the tumour scene, whose
        support of H, as a fraction of the spread state's, went 0.2 -> 0.44 (t = 1.5), 0.54 (t = 3),
        0.92 (t = 30): the cells spread about like sqrt(t), fully over the paper's t = 30.
        """
        if dt is None or not math.isfinite(self.spread_per_step):
            return self.per_step * n_steps
        t_end = n_steps * dt
        mean_g = (
            (2 / 3) * math.sqrt(t_end / T_SPREAD) if t_end <= T_SPREAD else 1 - T_SPREAD / (3 * t_end)
        )  # mean of min(1, sqrt(t / T)) over [0, t_end]
        extra = max(self.spread_per_step - self.per_step, 0.0)
        return (self.per_step + extra * mean_g) * n_steps

    def upper(self, n_steps: int) -> float:
        """The cost if every step cost what the spread state's does (or, without that probe, with the cost
        proportional to the support of H, growing at the probe's rate up to ``bound``)."""
        if math.isfinite(self.spread_per_step):
            return max(self.spread_per_step, self.per_step) * n_steps
        n0, n1 = max(self.n_support_start, 1.0), max(self.n_support_end, 1.0)
        growth = max(n1 - n0, 0.0) / max(self.steps, 1)  # points per step
        support = np.minimum(n1 + growth * np.arange(n_steps), max(self.bound, n1))
        return float(self.per_step * support.sum() / ((n0 + n1) / 2))


T_SPREAD = 30.0  # model time over which cells spread from their cluster (see Probe.seconds)


def spread_config(config):
    """``config`` with its cells placed apart on a lattice over the domain (polarities as drawn): the state
    cells spread to, whose support of H costs a step most. None if the cells are given explicitly."""
    # deferred, start-up: loads pydantic (importing this module alone does not)
    from ..config.schema import RunConfig

    n = config.cells.count
    domain = [list(map(float, axis)) for axis in config.grid.domain]
    dim = len(domain)
    k = math.ceil(n ** (1 / dim))
    axes = [[lo + (i + 0.5) * (hi - lo) / k for i in range(k)] for lo, hi in domain]
    lattice = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)[:n]
    data = config.model_dump(mode="json")
    data["cells"]["positions"] = lattice.tolist()  # polarities stay the draw's
    return RunConfig.model_validate(data)


class _ProbeStop(Exception):
    """Ends a timing run once it has timed enough (the run then reports 'failed': it is not kept)."""


def needs_spread_probe(config) -> bool:
    """Whether the cost of a step follows the support of H and the run is long enough for the cells to spread."""
    # deferred, start-up: loads pydantic (importing this module alone does not)
    from ..config.schema import PyPdeStepper

    return not isinstance(config.stepper, PyPdeStepper) and config.time.t_end >= T_SPREAD / 10


def probe(
    config,
    steps: int = PROBE_STEPS,
    warmup: int = WARMUP_STEPS,
    seconds: float = PROBE_SECONDS,
    max_steps: int = PROBE_MAX_STEPS,
    spread: bool | None = None,
) -> Probe:
    """Time ``config`` (``_time_steps``), and (``spread``; default ``needs_spread_probe``) the same with its
    cells apart (``spread_config``)."""
    spread = needs_spread_probe(config) if spread is None else spread
    per_step, window, n_start, n_end = _time_steps(config, steps, warmup, seconds, max_steps)
    timed = Probe(
        per_step=per_step, steps=window, n_support_start=n_start, n_support_end=n_end, bound=support_bound(config)
    )
    if spread:
        timed.spread_per_step, _, timed.spread_support, _ = _time_steps(
            spread_config(config), steps, warmup, seconds, max_steps
        )
    return timed


def _time_steps(config, steps: int, warmup: int, seconds: float, max_steps: int) -> tuple[float, int, float, float]:
    """(s per step, steps timed, support of H at the window's start and end) of ``config``'s steps after
    ``warmup`` (compilation, lazy or not, excluded): at least ``steps``, then on until ``seconds`` of
    stepping (at most ``max_steps``, never past the run's end).

    The cost per step is the window's mean, rare slow steps included: on a 48 x 48
    grid the median step is 0.14 ms and the mean 0.5-0.6 ms in every window, the
    rest in steps of 10-16 ms, so a median (or clipping) would understate runs 4x.
    """
    # deferred, start-up: loads numba and scipy (importing this module alone does not)
    from ..model.compile_watch import CompileWatch

    # deferred, start-up: loads numba, py-pde, scipy... (importing this module alone does not)
    from ..simulation.simulate import run

    dt = config.time.dt
    total = min(config.time.steps, warmup + max(steps, max_steps))
    every = max(1, total // 20)
    short = config.model_copy(
        update={
            "time": config.time.model_copy(update={"t_end": total * dt}),
            "output": config.output.model_copy(update={"field_interval": every * dt, "cell_interval": total * dt}),
        }
    )
    stamps = np.full(total + 1, np.nan)
    watch = CompileWatch()

    def clock(step: int, n: int) -> None:
        # CPU time of this process: what a step costs on a core of its own, whatever else shares the machine
        # (wall time here swung 2x with the load of other processes); a run on numba's threads counts them all.
        # Numba's compilation within the steps is left out
        now = watch.compute_cpu()
        stamps[step] = now
        if step >= warmup + steps and now - stamps[warmup] > seconds:
            raise _ProbeStop(step)

    with watch:
        ds = run(short, progress=clock)
    taken = int(np.flatnonzero(np.isfinite(stamps))[-1]) if np.isfinite(stamps).any() else 0
    first = min(warmup, max(taken - 1, 0))
    durations = np.diff(stamps[first : taken + 1])
    if durations.size == 0 or not np.isfinite(durations).all():
        raise RuntimeError(f"the timing run of {config.name} took no steps ({ds.attrs.get('failure_reason', '')})")
    per_step = float(durations.mean())
    recorded = ds["step"].values
    support = ds["n_support"].values
    inside = (recorded >= first) & (recorded <= taken) & np.isfinite(support)
    n_start = float(support[inside][0]) if inside.any() else float("nan")
    n_end = float(support[inside][-1]) if inside.any() else float("nan")
    window = int(recorded[inside][-1] - recorded[inside][0]) if inside.sum() > 1 else taken - first
    return per_step, max(window, 1), n_start, n_end


def probe_seconds_per_step(config, steps: int = PROBE_STEPS) -> float:
    """Seconds per step of ``config`` from a short timing run (warm-up excluded)."""
    return probe(config, steps).per_step


@dataclass
class Estimate:
    """Expected compute time of the runs still to do, by cost class, and where each figure came from."""

    rows: list[tuple[str, int, float, str]] = field(default_factory=list)  # class, runs, s per run, source
    upper: dict[int, float] = field(default_factory=dict)  # row index -> upper figure of s per run (probes)
    per_run: dict[str, float] = field(default_factory=dict)  # run id -> its estimated seconds (nan: none)

    @property
    def seconds(self) -> float:
        """All of it; runs not timed (a spent timing budget) count as the mean of those timed (nan if none was)."""
        if not self.per_run:
            return sum(n * s for _, n, s, _ in self.rows)
        known = [s for s in self.per_run.values() if math.isfinite(s)]
        return sum(known) * len(self.per_run) / len(known) if known else math.nan

    def lines(self) -> list[str]:
        if not self.rows:
            return ["  cost: nothing to run"]
        out = [
            f"  cost: about {format_duration(self.seconds)} of compute for {sum(n for _, n, _, _ in self.rows)} "
            f"runs (divide by the number of workers)"
        ]
        for i, (text, n, s, source) in enumerate(self.rows):
            more = f"; at most {format_duration(self.upper[i])}" if i in self.upper else ""
            out.append(f"    {n:>5} x {format_duration(s):>7}  {text}  ({source}{more})")
        return out


def estimate_sweep(
    folder, runs, todo, probe: bool = True, max_probes: int | None = None, probe_budget: float | None = None
) -> Estimate:
    """Cost of ``todo`` run by run: from earlier results in ``folder``, else (``probe``) short timing runs per
    class; with more than ``max_probes`` classes to time, none is timed (their cost is nan); past
    ``probe_budget`` seconds of timing runs, the classes left are not timed either."""
    earlier = _per_step_from_results(folder) if Path(folder).is_dir() else {}
    classes: dict[tuple, list] = {}
    for planned in todo:
        classes.setdefault(cost_class(planned.config), []).append(planned)
    estimate = Estimate()
    if max_probes is not None and sum(key not in earlier for key in classes) > max_probes:
        probe = False
    started = time.monotonic()
    for key, members in classes.items():
        steps = round(sum(p.config.time.steps for p in members) / len(members))
        within = probe_budget is None or time.monotonic() - started < probe_budget
        if key in earlier:
            per_step = sorted(earlier[key])[len(earlier[key]) // 2]
            cost = {p.run_id: per_step * p.config.time.steps for p in members}
            source = f"median of {len(earlier[key])} earlier runs"
        elif probe and within:
            config = members[0].config
            timed = _probe(config)
            cost = {p.run_id: timed.seconds(p.config.time.steps, p.config.time.dt) for p in members}
            if math.isfinite(timed.spread_per_step):
                estimate.upper[len(estimate.rows)] = timed.upper(steps)
            source = f"timing runs of {PROBE_STEPS}+ steps" + (
                ", cells as drawn and spread apart" if math.isfinite(timed.spread_per_step) else ""
            )
        else:
            estimate.rows.append(
                (
                    class_text(key),
                    len(members),
                    math.nan,
                    "no earlier runs; timing skipped" + ("" if within else " (timing budget spent)"),
                )
            )
            estimate.per_run.update({p.run_id: math.nan for p in members})
            continue
        estimate.per_run.update(cost)
        estimate.rows.append((class_text(key), len(members), sum(cost.values()) / len(members), source))
    return estimate


_probe = probe  # estimate_sweep's argument ``probe`` hides the function
