"""``angio-sweep params`` and ``scenes``: the model parameters and the built-in scenes."""

from __future__ import annotations

import argparse

from ..config.scenes import SCENES, scene_names
from ..model.params import params_table
from .common import EXIT_OK


def params(args: argparse.Namespace) -> int:

    print(params_table())
    return EXIT_OK


def scenes(args: argparse.Namespace) -> int:

    width = max(map(len, scene_names()))
    for name in scene_names():
        print(f"{name:<{width}}  {SCENES[name]['description']}")
    return EXIT_OK
