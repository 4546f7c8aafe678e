"""cli show: every attribute on request, and a closed pipe ends it quietly."""

from __future__ import annotations

import io
import shlex
import subprocess
import sys

import numpy as np
import xarray as xr

from angio_sweep.cli import main as cli
from angio_sweep.sweep import runfile


def _result_file(tmp_path, n_attrs=40, filler=""):
    attrs = {f"attr_{i:04d}": f"{i}{filler}" for i in range(n_attrs)}
    attrs["status"] = "completed"
    attrs["experiment_file"] = "[experiment]\nname = 'long'\n" + "# filler\n" * 100
    path = tmp_path / "run.nc"
    xr.Dataset({"f": ("x", np.zeros(3))}, attrs=attrs).to_netcdf(path, engine=runfile.ENGINE)
    return path, attrs


def test_show_attrs_prints_every_attribute_one_per_line(tmp_path, capsys):
    path, attrs = _result_file(tmp_path)
    assert cli.main(["show", str(path), "--attrs"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(attrs)
    assert "attr_0039 = 39" in lines and "status = completed" in lines
    (long,) = [line for line in lines if line.startswith("experiment_file = ")]
    assert long.startswith("experiment_file = [experiment] name = 'long' # filler")
    assert long.endswith(" characters, truncated)") and len(long) < 300


class _ClosedPipe(io.StringIO):
    """A stdout whose reader has gone, as with ``angio-sweep show FILE | head -1``."""

    def write(self, text):
        raise BrokenPipeError(32, "Broken pipe")

    def fileno(self):
        return -1


def test_show_into_a_closed_pipe_ends_quietly(tmp_path, monkeypatch, capsys):
    path, _ = _result_file(tmp_path)
    redirected = []
    monkeypatch.setattr(cli.os, "dup2", lambda *fds: redirected.append(fds))  # pytest's stdout stays
    for extra in ([], ["--attrs"]):
        monkeypatch.setattr(cli.sys, "stdout", _ClosedPipe())
        assert cli.main(["show", str(path), *extra]) == 141
        assert capsys.readouterr().err == ""
    assert len(redirected) == 2


def test_show_piped_into_head_has_no_broken_pipe_message(tmp_path):
    path, _ = _result_file(tmp_path, n_attrs=2000, filler=" x" * 90)  # more than a pipe's buffer
    shown = subprocess.run(
        f"{shlex.quote(sys.executable)} -m angio_sweep.cli.main show --attrs {shlex.quote(str(path))} | head -1",
        shell=True,
        capture_output=True,
        text=True,
        check=True,
    )
    assert shown.stdout.startswith("attr_0000 = 0")
    assert "Broken pipe" not in shown.stderr and "Traceback" not in shown.stderr, shown.stderr
