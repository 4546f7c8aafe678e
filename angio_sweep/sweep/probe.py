"""Run files opened first in a separate process: some damaged netCDF files crash the library that opens them.

A flipped byte in a file's HDF5 metadata can make netCDF-C or HDF5 crash the
process that opens it (a segmentation fault), not raise an error. Before this
process opens a file it has not seen whole, ``check`` has a child process
(``probe_child.py``: netCDF4 alone, started with ``subprocess``, never
forked) open it the way xarray does, and with ``data`` read every value.
A child that dies or does not finish in time names the file: it is
``UnsafeFile`` (an ``OSError``), which every reader already reports as a
damaged file, naming it, and which ``run`` computes again.

One child looks at every file of the folder not yet known (a run folder's
runs, an analysis folder's tables), so that a folder costs one child's start
(a Python process importing netCDF4) however many files it holds, and per
file about what opening it here costs (``angio-sweep bench-probe``); the
child that died is replaced, and the files after the one that killed it go
to the new one.

What is known is kept per file version (size and mtime, as the run index
keeps them): a file this process wrote (``trust``), a file the run index
describes (its entries are registered when it is read), a file a child
opened. A folder whose index is whole is never probed; a folder copied
without its index is probed once, then indexed. Damage behind a current
index entry (bit rot that keeps the size and mtime) is found by ``forget``
then ``check`` (``status --verify``, ``run --verify``).
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ENABLED = True  # False: open files in this process unprobed (the benchmark's baseline in the same process)
START_TIMEOUT = 120.0  # seconds for a child to import netCDF4 (a loaded machine)
FILE_TIMEOUT = 30.0  # seconds for one file's metadata; reading its data adds the time of READ_RATE
READ_RATE = 20e6  # bytes per second: the slowest decompression expected
SUFFIX = ".nc"
_CHILD = Path(__file__).with_name("probe_child.py")

# absolute path -> (stamp, data tried, data read without an error, problem or None)
_known: dict[str, tuple[tuple[int, int], bool, bool, str | None]] = {}
_lock = threading.Lock()  # one probe at a time (dask's threads read run files)
_unavailable: list[str] = []  # why no child could be started (then files are opened unprobed)
spawned = 0  # children started in this process (for the tests and the benchmark)


class UnsafeFile(OSError):
    """A file whose opening crashed a child process or did not finish: it is not opened here."""


def stamp(path) -> tuple[int, int] | None:
    """(mtime_ns, size) of a file, None if it is absent (a symbolic link's own: readers refuse links)."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size)


def _key(path) -> str:
    return os.path.abspath(path)


def trust(path, signature=None, data: bool = True) -> None:
    """``path`` at ``signature`` (its current one if None) needs no probe: written by this process (``data``:
    every value as in memory), or described by the run index (``data``: read back whole when indexed). A caller
    that checks its data still reads it (``check`` returns False): only a child's reading counts as a check."""
    signature = stamp(path) if signature is None else tuple(signature)
    if signature is not None:
        _known[_key(path)] = (signature, data, False, None)


def forget(paths) -> None:
    """Forget what is known of ``paths``: the next ``check`` opens them in a child again (a verification)."""
    for path in paths:
        _known.pop(_key(path), None)


def check(path, data: bool = False) -> bool:
    """Raise ``UnsafeFile`` if opening ``path`` (``data``: and reading every value) crashes or hangs a child.

    Returns whether a child read every value of the file without an error (the caller need not read them
    again to check them). Absent files, and every file with the probe off, pass unprobed (False)."""
    signature = stamp(path)
    if signature is None or not ENABLED:
        return False
    verdict = _verdict(path, signature, data)
    if verdict is None:
        with _lock:
            if (verdict := _verdict(path, signature, data)) is None:
                probe_files(_unknown_beside(Path(path), data), data)
                verdict = _verdict(path, signature, data)
    if verdict is None:  # no child could be started: as before the probe
        return False
    data_read, problem = verdict
    if problem is not None:
        raise UnsafeFile(problem)
    return data_read


def _verdict(path, signature, data: bool) -> tuple[bool, str | None] | None:
    """(data read without an error, problem) of what is known of this version of ``path``, None if unknown."""
    known = _known.get(_key(path))
    if known is None or known[0] != signature:
        return None
    _, data_tried, data_ok, problem = known
    if data and not data_tried and problem is None:
        return None
    return data_ok, problem


def _unknown_beside(path: Path, data: bool) -> list[Path]:
    """``path`` and the other files of its folder with its suffix that are not known (at the level asked)."""
    out = [path]
    try:
        with os.scandir(path.parent) as entries:
            names = sorted(
                e.name
                for e in entries
                if e.name.endswith(path.suffix) and not e.name.startswith(".") and e.is_file(follow_symlinks=False)
            )  # links: never followed (readers refuse them)
    except OSError:
        return out
    for name in names:
        other = path.parent / name
        if other != path and (signature := stamp(other)) is not None and _verdict(other, signature, data) is None:
            out.append(other)
    return out


def probe_files(paths: list[Path], data: bool) -> None:
    """Open ``paths`` in children (one, and one more after each crash) and record a verdict for each
    (``check`` calls it; public for the benchmark)."""
    global spawned
    pending = [(p, stamp(p)) for p in paths]
    while pending and not _unavailable:
        spawned += 1
        done = _one_child(pending, data)
        pending = pending[done:]


def _one_child(pending: list[tuple[Path, tuple | None]], data: bool) -> int:
    """Run one child over ``pending``; return how many files it gave a verdict for (the one that killed it
    included)."""
    try:
        proc = subprocess.Popen(
            [sys.executable, "-u", "-P", str(_CHILD)],  # -P: the script's folder is not put on sys.path
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
    except OSError as err:
        _unavailable.append(f"no probe process ({err})")
        return len(pending)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=_pump, args=(proc.stdout, lines), daemon=True).start()
    threading.Thread(target=_feed, args=(proc.stdin, [str(p) for p, _ in pending], data), daemon=True).start()
    try:
        if _next(lines, START_TIMEOUT) != ["ready"]:
            _unavailable.append("the probe process did not start (netCDF4 not importable?)")
            return len(pending)
        for i, (path, signature) in enumerate(pending):
            if _next(lines, FILE_TIMEOUT) != ["start", str(i)]:
                if i > 0:
                    return i  # ended between files: those left go to the next child
                _record(path, signature, data, False, _why(proc))  # so that every child makes progress
                return 1
            size = signature[1] if signature else 0
            line = _next(lines, FILE_TIMEOUT + (size / READ_RATE if data else 0.0))
            if line is None:  # ended or timed out inside this file
                _record(path, signature, data, False, _why(proc))
                return i + 1
            # an error line: a clean error, which this process meets again when it opens the file
            _record(path, signature, data, line[:1] == ["ok"] and data, None)
        return len(pending)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def _record(path: Path, signature, data_tried: bool, data_ok: bool, problem: str | None) -> None:
    if signature is not None and stamp(path) == signature:  # not replaced while it was looked at
        _known[_key(path)] = (signature, data_tried, data_ok, problem)


def _why(proc: subprocess.Popen) -> str:
    """What happened to a child that gave no verdict on a file: killed by a signal, exited, or still busy."""
    try:
        code = proc.wait(timeout=2.0)
    except subprocess.TimeoutExpired:
        return f"opening it did not finish within {FILE_TIMEOUT:g} s (the netCDF library hangs on it)"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"opening it crashes the netCDF library ({name}, in a separate process)"
    return f"opening it ended a separate process (exit {code})"


def _pump(stream, lines: queue.Queue) -> None:
    for line in stream:
        lines.put(line.split(maxsplit=2))
    lines.put(None)


def _feed(stream, paths: list[str], data: bool) -> None:
    try:
        for path in paths:
            stream.write(json.dumps([path, data]) + "\n")
        stream.close()
    except (OSError, ValueError):  # the child died: its reader notices
        pass


def _next(lines: queue.Queue, timeout: float | None) -> list[str] | None:
    """The child's next line (split), None at its end or after ``timeout`` seconds."""
    deadline = None if timeout is None else time.monotonic() + timeout
    try:
        return lines.get(timeout=None if deadline is None else max(deadline - time.monotonic(), 0.0))
    except queue.Empty:
        return None
