"""Shared fixtures: seeded generators, figures closed after each test, experiment files; the ``threads`` marker.

``experiment_text(...)`` is the small tumour experiment most tests run (16 x 16, a few steps), with its
variations as keywords; the ``experiment_file`` fixture writes it (or any text) into the test's folder.
Test modules import the text builder as ``from conftest import experiment_text`` (pytest puts this folder
on the path) where a module-level constant needs it; ``tmpfs(size)`` mounts a small file system (a real full
disk, a real read-only folder) the same way.
"""

import contextlib
import subprocess
import uuid
from pathlib import Path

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


@pytest.fixture
def experiment_file(tmp_path):
    """Write an experiment file into the test's folder: ``experiment_file(text=None, filename=..., **keywords)``;
    without ``text`` it is ``experiment_text(**keywords)``. Returns its path."""

    def write(text: str | None = None, filename: str = "experiment.toml", **keywords) -> Path:
        path = tmp_path / filename
        path.write_text(experiment_text(**keywords) if text is None else text)
        return path

    return write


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
