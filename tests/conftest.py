"""Shared fixtures: seeded generators, figures closed after each test, experiment files; the ``threads`` marker.

``experiment_text(...)`` is the small tumour experiment most tests run (16 x 16, a few steps), with its
variations as keywords; the ``experiment_file`` fixture writes it (or any text) into the test's folder.
Test modules import the text builder as ``from conftest import experiment_text`` (pytest puts this folder
on the path) where a module-level constant needs it; ``tmpfs(size)`` likewise, a small disk to fill, and
``ONE_D`` and ``three_d(shape)``, the sections that set the scenes in d = 1 and d = 3, and
``flip_byte_in(path, variable)``, damage where only a data check finds it.
"""

import contextlib
import os
import subprocess
import uuid
from pathlib import Path

import h5py
import numpy as np
import pytest


def experiment_text(
    name: str = "tiny",
    *,
    seed: int | None = None,
    shape: int = 16,
    t_end: float = 0.02,
    field_interval: float | None = 0.01,
    cell_interval: float | None = 0.01,
    replicates: int | None = None,
    axes: tuple[tuple[str, str, list], ...] = (),
    extra: str = "",
) -> str:
    """An experiment file of the tumour scene on ``shape`` x ``shape`` to ``t_end``; each axis is
    ``(name, key, values)``; ``None`` leaves a key out; ``extra`` is appended as it is."""
    lines = ["", "[experiment]", f'name = "{name}"', 'scene = "tumour"']
    if seed is not None:
        lines.append(f"seed = {seed}")
    lines += ["[grid]", f"shape = [{shape}, {shape}]", "[time]", f"t_end = {t_end!r}"]
    output = [
        f"{key} = {value!r}"
        for key, value in (("field_interval", field_interval), ("cell_interval", cell_interval))
        if value is not None
    ]
    if output:
        lines += ["[output]", *output]
    if replicates is not None:
        lines += ["[sweep]", f"replicates = {replicates}"]
    for axis_name, key, values in axes:
        lines += ["[[sweep.axes]]", f'name = "{axis_name}"', f'key = "{key}"', f"values = {values!r}"]
    return "\n".join(lines) + "\n" + extra


# the sections that move a 2-D scene to d = 1 (cells near x = 0, a linear VEGF) or d = 3 (a Gaussian VEGF at +x)
ONE_D = {
    "grid": {"domain": [[0.0, 50.0]], "shape": [200]},
    "cells": {
        "count": 5,
        "position_mean": [0.05],
        "position_std": [1.0],
        "polarity_mean": [1.0],
        "polarity_std": [0.0],
    },
    "vegf": {"kind": "linear", "slope": [100.0]},
}


def three_d(shape: list[int]) -> dict:
    """The d = 3 sections on a 20 x 20 x 20 box of ``shape`` points."""
    return {
        "grid": {"domain": [[0.0, 20.0], [-10.0, 10.0], [-10.0, 10.0]], "shape": list(shape)},
        "cells": {
            "count": 6,
            "position_mean": [0.05, 0.0, 0.0],
            "position_std": [1.0, 3.0, 3.0],
            "polarity_mean": [1.0, 0.0, 0.0],
            "polarity_std": [0.0, 0.0, 0.0],
        },
        "vegf": {"kind": "gaussian", "amplitude": 1000.0, "rate": 0.001, "centre": [20.0, 0.0, 0.0]},
    }


@pytest.fixture
def experiment_file(tmp_path):
    """Write an experiment file into the test's folder: ``experiment_file(text=None, filename=..., **keywords)``;
    without ``text`` it is ``experiment_text(**keywords)``. Returns its path."""

    def write(text: str | None = None, filename: str = "experiment.toml", **keywords) -> Path:
        path = tmp_path / filename
        path.write_text(experiment_text(**keywords) if text is None else text)
        return path

    return write


def flip_byte_in(path: Path, variable: str) -> None:
    """Flip one byte in the middle of ``variable``'s first stored chunk (its data, not the file's metadata)."""
    with h5py.File(path, "r") as h5:
        info = h5[variable].id.get_chunk_info(0)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + info.size // 2)
        byte = fh.read(1)[0]
        fh.seek(-1, os.SEEK_CUR)
        fh.write(bytes([byte ^ 0xFF]))


@contextlib.contextmanager
def tmpfs(size: str, where: Path | None = None):
    """A fresh tmpfs of ``size`` ("4m", "300k") at ``where`` (default: a new folder in /tmp), unmounted on exit;
    the test is skipped where it cannot be mounted (mounting needs root)."""
    mount = Path(where) if where is not None else Path(f"/tmp/angio-sweep-test-{uuid.uuid4().hex[:8]}")
    mount.mkdir(exist_ok=where is not None)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mount)], capture_output=True)
    if done.returncode:
        mount.rmdir()
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)  # -l: HDF5 may hold a handle after ENOSPC
        with contextlib.suppress(OSError):
            mount.rmdir()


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
