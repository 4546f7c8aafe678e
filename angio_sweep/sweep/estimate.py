"""What a sweep will cost: seconds per step from earlier results in the folder, else from a short timing run."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .progress import format_duration
from .storage import RUN_SUFFIX, read_status

PROBE_STEPS = 100


def cost_class(config) -> tuple:
    """Runs of a class cost about the same per step: same stepper, grid and number of cells."""
    return (config.stepper.name, tuple(config.grid.shape), config.cells.count)


def class_text(key: tuple) -> str:
    name, shape, cells = key
    return f"{name}, {' x '.join(map(str, shape))} grid, {cells} cells"


def per_step_by_class(statuses) -> dict[tuple, list[float]]:
    """Seconds per step of the completed runs among ``statuses`` (run-file status attributes), by cost class."""
    from ..config.schema import RunConfig

    out: dict[tuple, list[float]] = {}
    for status in statuses:
        if not status or status.get("status") != "completed" or not status.get("steps_taken"):
            continue
        try:
            config = RunConfig.model_validate_json(status["config_json"])
        except Exception:  # noqa: BLE001 - a file of another version: no estimate from it
            continue
        out.setdefault(cost_class(config), []).append(float(status["wall_time"]) / int(status["steps_taken"]))
    return out


def _per_step_from_results(folder: Path) -> dict[tuple, list[float]]:
    """Seconds per step of earlier completed runs in ``folder``, by cost class."""
    return per_step_by_class(read_status(path) for path in Path(folder).glob(f"*{RUN_SUFFIX}"))


def probe_seconds_per_step(config, steps: int = PROBE_STEPS) -> float:
    """Seconds per step of ``config`` from a short run of ``steps`` steps (compilation excluded).

    Early steps cost about what later ones do: the work per step follows the
    number of grid points near cells, which moves but does not grow much.
    """
    from ..model.simulate import run

    t_probe = steps * config.time.dt
    short = config.model_copy(update={
        "time": config.time.model_copy(update={"t_end": t_probe}),
        "output": config.output.model_copy(update={"field_interval": t_probe, "cell_interval": t_probe}),
    })
    ds = run(short)
    timed = ds.attrs.get("solver_time", math.nan) + ds.attrs.get("tracker_time", math.nan)
    seconds = timed if math.isfinite(timed) and timed > 0 else ds.attrs["wall_time"]
    return seconds / max(int(ds.attrs["steps_taken"]), 1)


@dataclass
class Estimate:
    """Expected compute time of the runs still to do, by cost class, and where each figure came from."""

    rows: list[tuple[str, int, float, str]] = field(default_factory=list)  # class, runs, s per run, source

    @property
    def seconds(self) -> float:
        return sum(n * s for _, n, s, _ in self.rows)

    def lines(self) -> list[str]:
        if not self.rows:
            return ["  cost: nothing to run"]
        out = [f"  cost: about {format_duration(self.seconds)} of compute for {sum(n for _, n, _, _ in self.rows)} "
               f"runs (divide by the number of workers)"]
        for text, n, s, source in self.rows:
            out.append(f"    {n:>5} x {format_duration(s):>7}  {text}  ({source})")
        return out


def estimate_sweep(folder, runs, todo, probe: bool = True) -> Estimate:
    """Cost of ``todo``: from earlier results in ``folder``, else (``probe``) a short timing run per class."""
    earlier = _per_step_from_results(folder) if Path(folder).is_dir() else {}
    classes: dict[tuple, list] = {}
    for planned in todo:
        classes.setdefault(cost_class(planned.config), []).append(planned)
    estimate = Estimate()
    for key, members in classes.items():
        steps = sum(p.config.time.steps for p in members) / len(members)
        if key in earlier:
            per_step = sorted(earlier[key])[len(earlier[key]) // 2]
            source = f"median of {len(earlier[key])} earlier runs"
        elif probe:
            per_step = probe_seconds_per_step(members[0].config)
            source = f"timing run of {PROBE_STEPS} steps"
        else:
            estimate.rows.append((class_text(key), len(members), math.nan, "no earlier runs; timing skipped"))
            continue
        estimate.rows.append((class_text(key), len(members), per_step * steps, source))
    return estimate

