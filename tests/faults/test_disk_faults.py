"""A full disk and a bad ``--out`` for every command that writes outside a plain ``run``: ``run`` of an
``[explore]`` file, ``plot``, ``sensitivity``, ``rerun``. Each exits 2 with one line naming the folder, no
traceback; what was there before is unchanged; no temporary is left; after space is freed the same command
completes.

Two ways to fill the disk: a real one (a tmpfs of a few hundred KiB, mounted when the tests may mount, else
skipped) and a simulated one (the atomic writer's final rename refuses with ENOSPC, or EROFS for a read-only
folder), which runs everywhere. Runs come from a test-only fake model, or a few steps of a 16 x 16 grid.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import shutil
import subprocess
import textwrap
import types
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from conftest import tmpfs

from angio_sweep.cli import main as cli
from angio_sweep.sweep import atomic
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.runner import SweepOptions, run_sweep

HEAD = """
[experiment]
name = "disk"
scene = "tumour"
seed = 3
[grid]
shape = [16, 16]
[time]
t_end = 0.004
"""
MORRIS = """
[sweep]
design = "morris"
samples = 3
[[sweep.ranges]]
key = "params.a1"
bounds = [0.0, 2.0]
[[sweep.ranges]]
key = "params.a2"
bounds = [0.0, 10.0]
"""
EXPLORE = """
[explore]
metric = "mass"
level = 4.0
key = "params.a1"
bracket = [1.0, 100.0]
scale = "log"
tol = 0.05
"""
REAL = """
[experiment]
name = "disk-real"
scene = "tumour"
[grid]
shape = [16, 16]
[time]
t_end = 0.02
[output]
field_interval = 0.01
"""


def fake_model(config, progress=None):
    """A ``simulate.run`` stand-in: 'mass' = a1 * a2 at every snapshot, in no time."""
    n = config.time.steps
    y = float(config.params.a1 * config.params.a2)
    ds = xr.Dataset(
        {"mass": ("time", [y, y]), "step": ("time", np.array([0, n]))}, coords={"time": [0.0, config.time.t_end]}
    )
    ds.attrs.update(status="completed", config_json=config.to_json(), wall_time=0.0, steps_taken=n, name=config.name)
    return ds


def experiment(tmp_path: Path, text: str, name: str = "disk.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def digests(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not p.name.startswith(".filler")
    }


def temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if ".tmp" in p.name]


def assert_clean_failure(code: int, err: str, folder: Path) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and str(folder) in lines[0], err


# --- a full disk, simulated: the final rename of every atomic write refuses ---------------------------


@pytest.fixture
def refuse_writes(monkeypatch):
    """``refuse(folder, code)``: every atomic write into ``folder`` fails at its rename with ``code`` (its
    temporary fully written, as when the disk fills at the last block); ``allow()`` lifts it."""
    state: dict = {"folder": None, "code": errno.ENOSPC}
    real = os

    def replace(src, dst, *a, **k):
        if state["folder"] is not None and Path(dst).resolve().is_relative_to(state["folder"]):
            raise OSError(state["code"], os.strerror(state["code"]), str(src))
        return real.replace(src, dst, *a, **k)

    proxy = types.SimpleNamespace(**{n: getattr(os, n) for n in dir(os) if not n.startswith("__")})
    proxy.replace = replace
    monkeypatch.setattr(atomic, "os", proxy)

    class Switch:
        def refuse(self, folder: Path, code: int = errno.ENOSPC) -> None:
            state.update(folder=Path(folder).resolve(), code=code)

        def allow(self) -> None:
            state["folder"] = None

    return Switch()


@pytest.fixture(scope="module")
def morris_folder(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("morris")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("angio_sweep.simulation.simulate.run", fake_model)
        run_sweep(
            load_experiment(experiment(tmp, HEAD + MORRIS)),
            SweepOptions(out_dir=tmp / "out", mode="serial", quiet=True),
        )
    return tmp / "out"


@pytest.fixture(scope="module")
def real_folder(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("real")
    result = run_sweep(
        load_experiment(experiment(tmp, REAL)), SweepOptions(out_dir=tmp / "out", mode="serial", quiet=True)
    )
    assert [o.status for o in result.outcomes] == ["completed"]
    return tmp / "out"


def _copy(folder: Path, tmp_path: Path) -> Path:
    dest = tmp_path / "copy"
    shutil.copytree(folder, dest)
    return dest


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS, errno.EACCES])
def test_sensitivity_on_a_refused_write_exits_2_naming_the_folder(morris_folder, tmp_path, refuse_writes, capsys, code):
    folder = _copy(morris_folder, tmp_path)
    before = digests(folder)
    refuse_writes.refuse(folder, code)
    assert_clean_failure(
        cli.main(["sensitivity", str(folder), "--resamples", "10", "--metric", "mass"]), capsys.readouterr().err, folder
    )
    assert digests(folder) == before and not temporaries(folder)
    refuse_writes.allow()
    assert cli.main(["sensitivity", str(folder), "--resamples", "10", "--metric", "mass"]) == 0
    assert (folder / "analysis" / "sensitivity.nc").is_file() and not temporaries(folder)


def test_sensitivity_charts_on_a_refused_write_exit_2_naming_figures(morris_folder, tmp_path, refuse_writes, capsys):
    folder = _copy(morris_folder, tmp_path)
    refuse_writes.refuse(folder / "figures")
    code = cli.main(["sensitivity", str(folder), "--resamples", "10", "--metric", "mass"])
    err = capsys.readouterr().err
    assert_clean_failure(code, err, folder / "figures")
    assert (folder / "analysis" / "sensitivity.nc").is_file()  # written before the charts: kept
    assert not temporaries(folder)


@pytest.mark.parametrize("code", [errno.ENOSPC])  # EROFS: test_a_real_read_only_folder
def test_plot_on_a_refused_write_exits_2_naming_the_folder(real_folder, tmp_path, refuse_writes, capsys, code):
    folder = _copy(real_folder, tmp_path)
    before = digests(folder)
    refuse_writes.refuse(folder, code)
    assert_clean_failure(cli.main(["plot", str(folder)]), capsys.readouterr().err, folder)
    assert digests(folder) == before and not temporaries(folder)
    refuse_writes.allow()
    assert cli.main(["plot", str(folder)]) == 0
    pngs = list((folder / "figures").glob("*.png"))
    assert pngs and all(p.read_bytes()[:4] == b"\x89PNG" for p in pngs) and not temporaries(folder)


def test_plot_into_an_out_that_is_a_file_exits_2(real_folder, tmp_path, capsys):
    out = tmp_path / "a-file"
    out.write_text("not a folder")
    assert_clean_failure(cli.main(["plot", str(real_folder), "--out", str(out)]), capsys.readouterr().err, out)
    assert out.read_text() == "not a folder"


def test_explore_on_a_refused_write_exits_2_and_resumes(tmp_path, refuse_writes, monkeypatch, capsys):
    monkeypatch.setattr("angio_sweep.simulation.simulate.run", fake_model)
    path = experiment(tmp_path, HEAD + EXPLORE)
    out = tmp_path / "out"
    # the first probes are written, then the disk fills: at the search's table
    refuse_writes.refuse(out / "analysis")
    code = cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"])
    assert_clean_failure(code, capsys.readouterr().err, out / "analysis")
    assert not temporaries(out)
    probes = sorted(p.name for p in out.glob("*.nc"))
    assert probes
    refuse_writes.allow()
    assert cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    assert (out / "analysis" / "explore.nc").is_file() and not temporaries(out)
    assert set(probes) <= {p.name for p in out.glob("*.nc")}


def test_explore_with_every_write_refused_exits_2(tmp_path, refuse_writes, monkeypatch, capsys):
    monkeypatch.setattr("angio_sweep.simulation.simulate.run", fake_model)
    path = experiment(tmp_path, HEAD + EXPLORE)
    out = tmp_path / "out"
    refuse_writes.refuse(out)
    code = cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"])
    assert_clean_failure(code, capsys.readouterr().err, out)
    assert not temporaries(out) and not list(out.glob("*.nc"))


def test_explore_into_an_out_that_is_a_file_exits_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("angio_sweep.simulation.simulate.run", fake_model)
    out = tmp_path / "a-file"
    out.write_text("not a folder")
    path = experiment(tmp_path, HEAD + EXPLORE)
    code = cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"])
    assert_clean_failure(code, capsys.readouterr().err, out)
    assert out.read_text() == "not a folder"


def test_rerun_on_a_refused_write_exits_2_naming_the_folder(real_folder, tmp_path, refuse_writes, capsys):
    run_file = next(real_folder.glob("*.nc"))
    out = tmp_path / "again"
    out.mkdir()
    refuse_writes.refuse(out)
    code = cli.main(["rerun", str(run_file), "--out", str(out), "--quiet"])
    assert_clean_failure(code, capsys.readouterr().err, out)
    assert not list(out.iterdir())
    refuse_writes.allow()
    assert cli.main(["rerun", str(run_file), "--out", str(out), "--quiet"]) == 0
    assert [p.name for p in out.iterdir()] == [run_file.name]


# --- a real full disk, and a real read-only folder: a small tmpfs -------------------------------------


@pytest.fixture
def small_disk(tmp_path):
    """``mount(kib)``: a tmpfs of that size at a fresh folder (skipped where mounting is not permitted);
    ``fill()`` takes the rest of its space, ``free()`` gives it back, ``read_only()`` remounts it read-only."""
    mounts = contextlib.ExitStack()

    class Disk:
        count = 0

        def mount(self, kib: int) -> Path:
            self.count += 1
            self.where = mounts.enter_context(tmpfs(f"{kib}k", tmp_path / f"disk{self.count}"))
            return self.where

        def fill(self) -> None:
            try:
                with open(self.where / ".filler", "wb") as fh:
                    while True:
                        fh.write(b"\0" * 4096)
                        fh.flush()
            except OSError as err:
                assert err.errno == errno.ENOSPC, err

        def free(self) -> None:
            (self.where / ".filler").unlink()

        def read_only(self) -> None:
            subprocess.run(["mount", "-o", "remount,ro", str(self.where)], check=True)

    with mounts:
        yield Disk()


def _onto(disk, folder: Path, spare_kib: int = 512) -> Path:
    files = [p for p in folder.rglob("*") if p.is_file()]
    pages = sum(-(-p.stat().st_size // 4096) for p in files)  # tmpfs holds whole pages
    dest = disk.mount(4 * pages + spare_kib) / folder.name
    shutil.copytree(folder, dest)
    return dest


@pytest.mark.parametrize("command", ["sensitivity", "plot"])
def test_a_real_full_disk_exits_2_then_resumes(morris_folder, real_folder, small_disk, capsys, command):
    folder = _onto(small_disk, *((morris_folder, 512) if command == "sensitivity" else (real_folder, 8192)))
    argv = [command, str(folder)] + (["--resamples", "10", "--metric", "mass"] if command == "sensitivity" else [])
    before = digests(folder)
    small_disk.fill()
    assert_clean_failure(cli.main(argv), capsys.readouterr().err, folder)
    assert digests(folder) == before and not temporaries(folder)
    small_disk.free()
    assert cli.main(argv) == 0, capsys.readouterr().err
    assert not temporaries(folder)


def test_a_real_full_disk_during_a_search_exits_2_then_resumes(tmp_path, small_disk, monkeypatch, capsys):
    monkeypatch.setattr("angio_sweep.simulation.simulate.run", fake_model)
    path = experiment(tmp_path, HEAD + EXPLORE)
    out = small_disk.mount(256) / "out"
    small_disk.fill()
    code = cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"])
    assert_clean_failure(code, capsys.readouterr().err, out)
    assert not temporaries(small_disk.where)
    small_disk.free()
    assert cli.main(["run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0, capsys.readouterr().err
    assert (out / "analysis" / "explore.nc").is_file() and not temporaries(out)


def test_a_real_read_only_folder(morris_folder, real_folder, small_disk, tmp_path, capsys):
    folder = _onto(small_disk, morris_folder)
    plotted = small_disk.where / "figures-of-real"
    plotted.mkdir()
    small_disk.read_only()
    assert_clean_failure(
        cli.main(["sensitivity", str(folder), "--resamples", "10", "--metric", "mass"]), capsys.readouterr().err, folder
    )
    code = cli.main(["plot", str(real_folder), "--out", str(plotted)])
    assert_clean_failure(code, capsys.readouterr().err, plotted)
    run_file = next(real_folder.glob("*.nc"))
    assert_clean_failure(
        cli.main(["rerun", str(run_file), "--out", str(plotted), "--quiet"]), capsys.readouterr().err, plotted
    )


def test_a_folder_that_is_not_there_is_not_a_failed_write(tmp_path, capsys):
    missing = tmp_path / "missing"
    assert cli.main(["sensitivity", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "cannot write" not in err and "sweep.json" in err, err
