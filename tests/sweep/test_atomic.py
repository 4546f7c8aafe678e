"""The atomic writer's durability: what it flushes to the disk, and when."""

from __future__ import annotations

import os

import pytest

from angio_sweep.sweep import atomic


@pytest.fixture
def flushed(monkeypatch):
    seen = []
    real = atomic._fsync_path
    monkeypatch.setattr(atomic, "_fsync_path", lambda path: (seen.append(path), real(path)))
    return seen


def test_a_durable_write_flushes_the_file_then_its_folder(tmp_path, flushed):
    """The rename survives a crash only when the folder is flushed too (POSIX), after the file."""
    path = atomic.write_atomic(tmp_path / "a.txt", lambda tmp: tmp.write_text("x"))
    assert path.read_text() == "x"
    assert len(flushed) == 2 and flushed[0].name.startswith(".a.txt.tmp-") and flushed[1] == tmp_path


def test_a_write_that_need_not_be_durable_flushes_nothing(tmp_path, flushed):
    atomic.write_atomic(tmp_path / "b.txt", lambda tmp: tmp.write_text("y"), durable=False)
    assert flushed == []
    assert (tmp_path / "b.txt").read_text() == "y"


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    (tmp_path / "c.txt").write_text("old")

    def fail(tmp):
        tmp.write_text("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        atomic.write_atomic(tmp_path / "c.txt", fail)
    assert (tmp_path / "c.txt").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["c.txt"]


def test_a_write_creates_the_folders_it_goes_into(tmp_path):
    path = atomic.write_atomic(tmp_path / "a" / "b" / "c.txt", lambda tmp: tmp.write_text("z"), durable=False)
    assert path.read_text() == "z"


def test_a_failed_write_frees_its_space_even_while_a_handle_is_open(tmp_path):
    """HDF5 keeps its file open after an ENOSPC: the temporary is emptied before it is removed, so its
    blocks are free at once, not when that handle closes."""
    handles = []

    def fail(tmp):
        fh = open(tmp, "wb")  # noqa: SIM115 - left open on purpose, as the failing writer leaves it
        handles.append(fh)
        fh.write(b"\0" * 65536)
        fh.flush()
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        atomic.write_atomic(tmp_path / "d.nc", fail)
    try:
        assert os.fstat(handles[0].fileno()).st_size == 0
        assert list(tmp_path.iterdir()) == []
    finally:
        handles[0].close()
