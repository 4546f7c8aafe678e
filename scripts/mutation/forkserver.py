"""A warm pytest for mutation runs: one process per module imports the heavy libraries once, then forks a
child per mutant that runs pytest on the mutated tree (the package itself is never imported in the parent,
so each child imports the mutant's source, fresh).

Measured at ed5f5b0 (2 cores, nice 19): a cold ``python -m pytest`` spends about 3 CPU s importing numpy,
scipy, numba, xarray, py-pde, pytest and hypothesis before the first test; a forked child starts with them
loaded.

Protocol (JSON lines over the server's stdin/stdout): the client sends ``{"args": [...], "order": [...] |
null, "log": path}``; the server forks, answers ``{"pid": N}`` at once (the child leads its own session, so
that a timeout can kill its whole group), then ``{"rc": code, "cpu": seconds}`` when the child ends (its CPU
from ``wait4``, which the client cannot see: the child is not the client's).
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path

# imported once in the server; a library missing here is just imported by each child
WARM = [
    "numpy",
    "scipy.sparse",
    "scipy.sparse.linalg",
    "scipy.stats",
    "numba",
    "pandas",
    "xarray",
    "netCDF4",
    "h5netcdf",
    "pde",
    "pydantic",
    "matplotlib",
    "matplotlib.pyplot",
    "SALib",
    "dask",
    "distributed",
    "psutil",
    "pytest",
    "_pytest.python",
    "hypothesis",
]


class Order:
    """A pytest plugin: keep only the tests named in ``order`` (node ids), and run them in that order."""

    def __init__(self, order: list[str]):
        self.rank = {nodeid: i for i, nodeid in enumerate(order)}

    def pytest_collection_modifyitems(self, config, items) -> None:
        kept = sorted((i for i in items if i.nodeid in self.rank), key=lambda i: self.rank[i.nodeid])
        config.hook.pytest_deselected(items=[i for i in items if i.nodeid not in self.rank])
        items[:] = kept


def _child(request: dict) -> int:
    os.setsid()
    fd = os.open(request["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)  # the protocol's pipe is not the tests' to read
    sys.dont_write_bytecode = True  # a mutant written within the same second as the last: no stale .pyc
    import pytest

    plugins = [Order(request["order"])] if request.get("order") is not None else []
    return int(pytest.main(request["args"], plugins=plugins))


def serve() -> None:
    for name in WARM:
        with contextlib.suppress(Exception):
            __import__(name)
    out = sys.stdout
    for line in sys.stdin:
        request = json.loads(line)
        pid = os.fork()
        if pid == 0:
            code = 3
            try:
                code = _child(request)
            finally:
                with contextlib.suppress(Exception):
                    sys.stdout.flush()
                    sys.stderr.flush()
                os._exit(code)
        out.write(json.dumps({"pid": pid}) + "\n")
        out.flush()
        _, status, usage = os.wait4(pid, 0)
        code = os.waitstatus_to_exitcode(status)
        out.write(json.dumps({"rc": code, "cpu": usage.ru_utime + usage.ru_stime}) + "\n")
        out.flush()


class Client:
    """The server, started in ``cwd`` with ``env`` (the module's: the scratch copy on the path, the JIT on or
    off), and the tests run through it."""

    def __init__(self, cwd: Path, env: dict):
        self.proc = subprocess.Popen(
            [sys.executable, __file__],
            cwd=cwd,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
        )

    def _read(self, timeout: float | None) -> dict | None:
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not ready:
            return None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError("the pytest server ended")
        return json.loads(line)

    def run(self, args: list[str], order: list[str] | None, log: Path, timeout: float) -> tuple[int | None, float]:
        """(exit code, CPU s) of pytest on ``args`` (only the tests in ``order``, in that order, when given);
        exit code None when stopped by ``timeout``."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({"args": args, "order": order, "log": str(log)}) + "\n")
        self.proc.stdin.flush()
        started = self._read(None)
        assert started is not None
        ended = self._read(timeout)
        if ended is None:  # the whole group: the tests may have started processes of their own
            with contextlib.suppress(OSError):
                os.killpg(started["pid"], signal.SIGKILL)
            ended = self._read(None)
            assert ended is not None
            return None, ended["cpu"]
        return ended["rc"], ended["cpu"]

    def close(self) -> None:
        with contextlib.suppress(Exception):
            assert self.proc.stdin is not None
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


if __name__ == "__main__":
    serve()
