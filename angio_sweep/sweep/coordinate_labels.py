"""The long_name and units of a sweep's coordinates (its axes and a points design's values), from the keys
their axes set: what ``folder`` labels the dimensions of ``open_sweep`` and ``sweep_points`` with."""

from __future__ import annotations

# long_name (and units) of the sweep coordinates that are no parameter (those come from model.params)
_KEY_ATTRS = {
    "seed": {"long_name": "random seed"},
    "vegf": {"long_name": "VEGF profile"},
    "scene": {"long_name": "scene (initial condition and geometry)"},
    "time.dt": {"long_name": "time step", "model_unit": "time unit"},
    "time.t_end": {"long_name": "end time", "model_unit": "time unit"},
    "grid.shape": {"long_name": "grid shape (points per axis)"},
    "cells.count": {"long_name": "number of cells"},
}
_POINT_ATTRS = {  # a study's point coordinates (sweep.study.StudyRun.coordinates)
    "point": {"long_name": "point of the study's design"},
    "role": {"long_name": "role of the run in the study"},
    "method": {"long_name": "time-stepping method"},
    "dt": _KEY_ATTRS["time.dt"],
    "grid": _KEY_ATTRS["grid.shape"],
    "substeps": {"long_name": "substeps per time step"},
    "t_end": _KEY_ATTRS["time.t_end"],
}


def coordinate_attrs(name: str, keys=()) -> dict[str, str]:
    """long_name and (for numbers in a model unit) CF units of a sweep coordinate, from its axis keys.

    ``params.<p>``: the parameter table's description and unit (units "1" with
    the model unit in ``model_units``: see simulation.dataset); seed, vegf, ...:
    ``_KEY_ATTRS``; a study's point coordinates: ``_POINT_ATTRS``; else the keys.
    """
    # deferred, start-up: loads numba, scipy and pydantic (importing this module alone does not)
    from ..model.params import PARAMS
    from ..simulation.dataset import model_units, with_unit

    keys = tuple(keys) or (name,)
    parts = []
    for key in keys:
        param = PARAMS.get(key.removeprefix("params.")) if key.startswith("params.") else None
        if param is not None:
            parts.append(
                {
                    "long_name": with_unit(f"{param.name}: {param.description}", param.unit),
                    **model_units(param.unit, param.name),
                }
            )
        else:
            known = dict(_KEY_ATTRS.get(key) or _POINT_ATTRS.get(name) or {"long_name": f"value of {key}"})
            unit = known.pop("model_unit", None)
            parts.append(
                {
                    **known,
                    **(
                        {"long_name": with_unit(known["long_name"], unit), **model_units(unit, known["long_name"])}
                        if unit
                        else {}
                    ),
                }
            )
    if len(parts) == 1:
        return parts[0]
    return {"long_name": "; ".join(p["long_name"] for p in parts), "comment": f"a zipped axis: {', '.join(keys)}"}
