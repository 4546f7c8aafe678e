"""The paper's scenes (section 4) as configuration defaults.

A scene is plain data: the defaults of a RunConfig. ``scene_defaults(name)``
returns them; experiment files and ``run_scene`` override any part. What a run
builds from its configuration (the VEGF profile as the kernels take it, the
seeded streams, the initial cells) is ``simulation.inputs``.
"""

from __future__ import annotations

import copy

from .errors import ConfigError

PAPER_DOMAIN = [[0.0, 50.0], [-25.0, 25.0]]  # eq. 4.1

_COMMON = {
    "seed": 0,
    "params": {"M": 1.0, "mu": 10.0},
    "grid": {"domain": PAPER_DOMAIN, "shape": [256, 256]},
    "time": {"t_end": 30.0, "dt": 0.002},
    "stepper": {"name": "auto"},
}

_CENTRE_DRAW = {  # eqs 4.2, 4.3
    "position_mean": [25.0, 0.0],
    "position_std": [1.0, 1.0],
    "polarity_mean": [0.0, 0.0],
    "polarity_std": [1.0, 1.0],
}

_LEFT_EDGE_DRAW = {  # eqs 4.4, 4.5 (and 4.7, 4.8 with a wider y spread)
    "position_mean": [0.05, 0.0],
    "position_std": [1.0, 1.0],
    "polarity_mean": [1.0, 0.0],
    "polarity_std": [0.0, 0.0],
    "x_floor": 0.05,
}

SCENES: dict[str, dict] = {
    "collision": {  # 4.1.1: repulsion only, c = 0
        "description": "10 cells near (25, 0), no VEGF: they spread by repulsion, then drift outwards (Figs 1, 2)",
        "cells": {"count": 10, **_CENTRE_DRAW},
        "vegf": {"kind": "none"},
    },
    "chemotaxis": {  # 4.1.2: c = 100 x
        "description": "10 cells near (25, 0) with c = 100 x: spread, then move to +x (Figs 3, 4)",
        "cells": {"count": 10, **_CENTRE_DRAW},
        "vegf": {"kind": "linear", "slope": [100.0, 0.0]},
    },
    "sprouting": {  # 4.2: 20 cells at the left edge, c = 100 x, ODE (M=0) or PDE (M=1)
        "description": "20 cells at the left edge with c = 100 x; M = 1 (PDE) by default, M = 0 is the ODE model (Figs 5-8)",
        "cells": {"count": 20, **_LEFT_EDGE_DRAW},
        "vegf": {"kind": "linear", "slope": [100.0, 0.0]},
    },
    "tumour": {  # 4.3: Gaussian source at (50, 0)
        "description": "20 cells at the left edge, y ~ N(0, 6), tumour VEGF source at (50, 0) (Figs 9-13)",
        "cells": {"count": 20, **_LEFT_EDGE_DRAW, "position_std": [1.0, 6.0]},
        "vegf": {"kind": "gaussian", "amplitude": 1000.0, "rate": 0.001, "centre": [50.0, 0.0]},
    },
}


def scene_names() -> list[str]:
    return sorted(SCENES)


def scene_defaults(name: str) -> dict:
    """The full default configuration (plain data) of a named scene."""
    if name not in SCENES:
        raise ConfigError([f"unknown scene '{name}'; expected one of: {', '.join(scene_names())}"])
    scene = copy.deepcopy(SCENES[name])
    scene.pop("description")
    data = copy.deepcopy(_COMMON)
    data.update(scene)
    data["scene"] = name
    data["name"] = name
    return data


def nested(key: str, value) -> dict:
    """``{"params": {"mu": value}}`` for the dotted key ``params.mu``."""
    out = value
    for part in reversed(key.split(".")):
        out = {part: out}
    return out


def merge_overrides(base: dict, overrides: dict) -> dict:
    """Deep-merge ``overrides`` into a copy of ``base``.

    A VEGF override with a different ``kind`` replaces the profile instead of
    merging into it (the parameters of one kind mean nothing to another); so does a
    stepper override with a different ``name``.
    """
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            tag = {"vegf": "kind", "stepper": "name"}.get(key)
            if tag and tag in value and value[tag] != out[key].get(tag):
                out[key] = copy.deepcopy(value)
            else:
                out[key] = merge_overrides(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out
