"""The run index: ``index.jsonl`` beside the runs, so that status, resume and open_sweep need not open every file.

One JSON line per indexed run file: its id, its stamp (mtime_ns and size,
not the inode: a folder copied with its times, ``cp -a``, keeps its index), its status attributes, whether its data was
read back whole (``verified``), and digests of its layout (variables, shapes,
coordinates) and of each attribute (what ``open_sweep`` needs to combine runs
without opening them). The runner appends a run's line right after renaming
its file into place; a reader that had to open a file the index did not cover
appends one too (best effort: a read-only folder keeps working, only slower).

The run files stay the source of truth. An entry counts only while its
stamp matches the file, so a file replaced, rewritten, truncated or
deleted behind the index's back is opened again; a missing, cut or garbled
index costs reading the files again, never a wrong answer. Each line carries
a check of itself (``_check``): an edited or damaged line is ignored and the
index compacted without it; damage to a file that keeps its stamp is found by
``verify_against_files`` (``status --verify``), which rebuilds the index from
the files. That is why
appends need no fsync and no lock: each line is one ``write`` on an O_APPEND
descriptor (whole among concurrent runners, like the run log); kill -9 between
a file's rename and its line leaves a file without an entry, which the next
reader indexes. In memory an entry is small (``RunIndex._compact``: attribute
names shared by the entries, digests interned), so that an index of thousands of
runs costs a few MB. Superseded lines are compacted away (``write_atomic``) when
they outnumber the live ones; a line another runner appends during the
compaction may be lost, and is rebuilt the same way.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
import sys
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from . import probe
from .atomic import write_atomic
from .integrity import ATTRS_DIGEST, NOFOLLOW, UNVERIFIED, inside_folder, plain
from .runfile import CORRUPT, INTEGRITY_KEY, STATUS_ATTRS, check_run, file_signature, inspect_run, read_status, run_path

INDEX = "index.jsonl"
INDEX_VERSION = 2  # 2: every line carries its own check (``_check``); lines of version 1 are read again from files
ENABLED = True  # False: read every file as before the index (the benchmark's baseline in the same process)
COMPACT_SLACK = 64  # compact once dead lines exceed the live ones by this many
STALE_TEMPORARY = 60.0  # seconds: an older temporary of a compaction is a killed writer's

# what an entry keeps of the status attributes (config_json only as its digest: it is long)
ENTRY_STATUS = tuple(k for k in STATUS_ATTRS if k != "config_json")


def digest(value) -> str:
    """A short digest of a value, equal for a value in memory and the same value read back from a run file."""
    if type(value) is str and len(value) <= _MEMO_LENGTH:  # most attributes: the same in every run of a sweep
        known = _MEMO.get(value)
        if known is None:
            if len(_MEMO) >= _MEMO_SIZE:
                _MEMO.clear()
            known = _MEMO[value] = _digest(value)
        return known
    return _digest(value)


_MEMO: dict[str, str] = {}
_MEMO_SIZE, _MEMO_LENGTH = 4096, 256  # at most ~1 MB; long strings (config_json: one per run) are not kept


def _digest(value) -> str:
    text = json.dumps(plain(value), sort_keys=True, default=str)
    return hashlib.blake2b(text.encode(), digest_size=8).hexdigest()


def layout_digest(ds) -> str:
    """Variables (names, dims, shape, kind, attributes) and coordinate values: equal digests mean runs
    that stack into a sweep with no alignment (``folder.open_sweep_folder``'s fast path)."""
    parts = []
    for name in sorted(ds.variables):
        var = ds.variables[name]
        kind = "str" if var.dtype.kind in "USO" else var.dtype.str
        part = [
            name,
            name in ds.coords,
            list(var.dims),
            list(var.shape),
            kind,
            {k: digest(v) for k, v in sorted(var.attrs.items())},
        ]
        if name in ds.coords:
            part.append(digest(var.values))
        parts.append(part)
    return hashlib.blake2b(json.dumps(parts).encode(), digest_size=8).hexdigest()


def attr_digest(value) -> str:
    """``digest``, but unique for a value holding NaN: it equals nothing, not even itself, as in
    ``folder._common_attrs`` (an attribute like failure_time = NaN is common to no two runs)."""
    if isinstance(value, (str, int)) or (isinstance(value, float) and value == value):  # no array: most attrs
        return digest(value)
    arr = np.asarray(value)
    if arr.dtype.kind == "f" and np.isnan(arr).any():
        return "nan-" + secrets.token_hex(8)
    return digest(value)


def describe(ds) -> dict:
    """What an entry records of a run's dataset (in memory as written, or as read back: the same)."""
    return {
        "status": {k: plain(ds.attrs[k]) for k in ENTRY_STATUS if k in ds.attrs},
        "layout": layout_digest(ds),
        "attrs": {k: attr_digest(v) for k, v in ds.attrs.items()},
    }


def same_config(status: dict, config_json: str) -> bool:
    """Whether a status (a file's attributes or an index entry's) is of this configuration."""
    if "config_json" in status:
        return status["config_json"] == config_json
    return status.get("config_digest") == digest(config_json)


def _entry_status(entry: dict) -> dict:
    status = {**entry["status"], "config_digest": entry["attrs"].get("config_json")}
    if ATTRS_DIGEST not in entry["attrs"]:  # a file written before attribute digests (``runfile.inspect_run``)
        status[INTEGRITY_KEY] = UNVERIFIED
    return status


class RunIndex:
    """A folder's index, read once; ``status`` answers from it or from the file, ``flush`` appends new entries."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.path = inside_folder(self.folder, INDEX)  # a symbolic link there is refused (OutsideFolderError)
        self.entries: dict[str, dict] = {}
        self.lines = 0
        self.pending: list[dict] = []
        self._names: dict[tuple, dict[str, int]] = {}  # the attribute names of entries: one mapping per set of names
        self.enabled = ENABLED
        self.rejected = 0  # lines whose check fails (edited or damaged): ignored, and the index is rebuilt
        self.reread = False  # entries forgotten (``forget``): the next flush rewrites the index from what stands
        if self.enabled:
            self._read()

    def _read(self) -> None:
        """Read the index line by line, each entry kept compact (``_compact``): a few hundred bytes per run."""
        try:
            fh = os.fdopen(os.open(self.path, os.O_RDONLY | NOFOLLOW), encoding="utf-8", errors="replace")
        except OSError:  # absent or unreadable: as good as absent, the files answer
            return
        with fh:
            try:
                for line in fh:
                    self.lines += 1
                    with contextlib.suppress(ValueError, TypeError, KeyError, AttributeError, RecursionError):
                        entry = json.loads(line)
                        if entry["v"] != INDEX_VERSION:
                            continue  # an older format: the files answer, and the next compaction drops it
                        if entry.pop("check", None) != _check(entry) or not isinstance(entry["run_id"], str):
                            self.rejected += 1  # an edited or damaged line: the file is the truth
                            continue
                        self.entries[entry["run_id"]] = self._compact(entry)  # the last line of a run wins
            except OSError:  # unreadable part-way: what was read stands, the files answer for the rest
                pass
        for rid, entry in self.entries.items():  # what the index describes needs no probe to be opened
            if "/" not in rid and not rid.startswith("."):
                probe.trust(run_path(self.folder, rid), entry["sig"], data=entry["verified"])

    def _compact(self, entry: dict) -> dict:
        """An entry with its names shared and its attribute digests as a ``Digests`` (no per-run key strings)."""
        out = {sys.intern(k): v for k, v in entry.items()}
        out["sig"] = tuple(entry["sig"])
        out["status"] = {sys.intern(k): v for k, v in entry["status"].items()}
        out["layout"] = sys.intern(entry["layout"])
        attrs = entry["attrs"]
        if not isinstance(attrs, Digests):
            names = tuple(attrs)
            positions = self._names.get(names)
            if positions is None:
                positions = self._names[names] = {sys.intern(k): i for i, k in enumerate(names)}
            out["attrs"] = Digests(positions, tuple(sys.intern(v) for v in attrs.values()))
        return out

    def entry(self, rid: str) -> dict | None:
        """The run's entry if it describes the file there now (same mtime and size), else None."""
        entry = self.entries.get(rid)
        if entry is None or entry["sig"] != _stamp(run_path(self.folder, rid)):
            return None
        return entry

    def status(self, rid: str, verify: bool = False) -> dict | None:
        """A run's status: from its entry if current (and, with ``verify``, read back whole when indexed),
        else from its file (``runfile.inspect_run``; the file is then indexed). None: no file."""
        path = run_path(self.folder, rid)
        if not self.enabled:
            return check_run(path) if verify else read_status(path)
        entry = self.entry(rid)
        if entry is not None and (entry["verified"] or not verify):
            return _entry_status(entry)
        signature = _stamp(path)
        status, described = inspect_run(path, verify=verify, look=describe)
        if described is not None and signature == _stamp(path):  # not replaced while being read
            self._add(rid, signature, described, verified=verify)
        elif status is not None and status.get("status") == CORRUPT:
            self.entries.pop(rid, None)
        return status

    def forget(self, rids) -> None:
        """Believe no entry of ``rids``: each file is read back whole (in a separate process, ``probe``) when
        next asked for with ``verify``, and the next ``flush`` rewrites the index without what was corrupt."""
        rids = list(rids)
        for rid in rids:
            self.entries.pop(rid, None)
        probe.forget(run_path(self.folder, rid) for rid in rids)
        self.reread = True

    def verify_against_files(self, rids) -> tuple[dict[str, dict | None], list[str]]:
        """Read every run's file back whole (``runfile.check_run``), then rebuild the index from the files.

        Returns ({run id: its status from its file}, findings): one line per entry that disagreed with its
        file (a corrupt file the index called sound, an edited status or wall time) and for the lines that
        failed their check when read. The rebuilt index (``compact``) holds only what the files say, so
        ``run`` acts on what was found: a corrupt file has no entry, is read back at triage and computed
        again. Raises the OSError of a failed rewrite (a read-only folder: the caller decides).
        """
        before, self.entries = self.entries, {}
        probe.forget(run_path(self.folder, rid) for rid in rids)  # read back whole again, in a separate process
        findings = []
        if self.rejected:
            findings.append(f"{self.path.name}: {self.rejected} edited or damaged line(s) ignored (their check failed)")
        statuses = {}
        for rid in rids:
            statuses[rid] = status = self.status(rid, verify=True)
            old = before.get(rid)
            if old is None or old["sig"] != _stamp(run_path(self.folder, rid)):
                continue  # the index did not describe this file: nothing it said was believed
            new = self.entries.get(rid)
            if new is None:
                said = old["status"].get("status", "?")
                findings.append(
                    f"{run_path(self.folder, rid).name}: the index said {said}, the file is "
                    f"{(status or {}).get('status', 'absent')}"
                )
            elif differ := _differing(old, new):
                findings.append(
                    f"{run_path(self.folder, rid).name}: the index disagreed with the file on {', '.join(differ)}"
                )
        self.pending.clear()
        self.compact()
        return statuses, findings

    def record(self, rid: str, ds) -> dict:
        """The entry of a run file just written from ``ds`` (its data is as in memory: verified)."""
        return self._add(rid, _stamp(run_path(self.folder, rid)), describe(ds), verified=True)

    def _add(self, rid: str, signature, described: dict, verified: bool) -> dict:
        entry = self._compact({"v": INDEX_VERSION, "run_id": rid, "sig": signature, "verified": verified, **described})
        self.entries[rid] = entry
        self.pending.append(entry)
        return entry

    def flush(self) -> None:
        """Append the new entries (one write); compact instead when dead lines outnumber the live ones.

        Raises the OSError of a failed write (the caller decides whether that matters). Lines that failed
        their check when read are dropped by compacting (the index rebuilt from the entries that stand)."""
        if (self.rejected or self.reread) and self.enabled:
            self.compact()
            return
        if not self.pending or not self.enabled:
            self.pending.clear()
            return
        if self.lines + len(self.pending) > 2 * len(self.entries) + COMPACT_SLACK:
            self.compact()
            return
        data = "".join(_line(e) for e in self.pending).encode()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | NOFOLLOW, 0o644)
        try:
            os.write(fd, data)
        finally:
            os.close(fd)
        self.lines += len(self.pending)
        self.pending.clear()

    def try_flush(self) -> None:
        """``flush`` for readers: a folder they cannot write to keeps working (without an index)."""
        with contextlib.suppress(OSError):
            self.flush()

    def compact(self) -> None:
        """Rewrite the index with the entries that still describe their files (atomically)."""
        live = [e for rid, e in self.entries.items() if self.entry(rid) is not None]
        for tmp in self.folder.glob(f".{INDEX}.tmp-*"):  # a compaction killed mid-way (a live one takes ms)
            with contextlib.suppress(OSError):
                if time.time() - tmp.stat().st_mtime > STALE_TEMPORARY:
                    tmp.unlink()

        def dump(tmp: Path) -> None:
            tmp.write_text("".join(_line(e) for e in live), encoding="utf-8")

        write_atomic(self.path, dump, durable=False)  # a cache: a crash loses at most work, never truth
        self.lines = len(live)
        self.rejected, self.reread = 0, False
        self.pending.clear()


def _stamp(path) -> tuple[int, int] | None:
    """(mtime_ns, size) of a run file, None if absent: what tells the version an entry describes."""
    signature = file_signature(path)
    return None if signature is None else signature[1:]


def _differing(old: dict, new: dict) -> list[str]:
    """What two entries of one file version say differently (status attributes, layout, attribute digests;
    a digest of a value holding NaN is unique by design: ``attr_digest``)."""
    out = [k for k in sorted(set(old["status"]) | set(new["status"])) if old["status"].get(k) != new["status"].get(k)]
    if old["layout"] != new["layout"]:
        out.append("the layout")
    old_attrs, new_attrs = dict(old["attrs"]), dict(new["attrs"])
    for k in sorted(set(old_attrs) | set(new_attrs)):
        a, b = old_attrs.get(k), new_attrs.get(k)
        if a != b and not (str(a).startswith("nan-") and str(b).startswith("nan-")) and k not in out:
            out.append(f"attribute {k}")
    return out


def _check(entry: dict) -> str:
    """A line's own check: a digest of the rest of it. An edited line (a status, a wall time) or a damaged one
    fails it and is ignored, the run's file read instead. It detects changes, not a forger who recomputes it:
    ``status --verify`` compares every entry with its file (``verify_against_files``)."""
    text = json.dumps(entry, separators=(",", ":"), default=str)
    return hashlib.blake2b(text.encode(), digest_size=8).hexdigest()


def _line(entry: dict) -> str:
    line = {**entry, "sig": list(entry["sig"]), "attrs": dict(entry["attrs"])}
    line = json.loads(json.dumps(line, default=str))  # as a reader parses it, so that the check is the reader's
    line["check"] = _check(line)
    return json.dumps(line, separators=(",", ":"), default=str) + "\n"


class Digests(Mapping):
    """An entry's attribute digests ({name: digest}, read-only), small: the names are one mapping shared by
    every entry with the same attribute names, the digests one tuple of interned strings (a digest equal in
    many runs is one string). What an index of thousands of runs keeps per run is this tuple."""

    __slots__ = ("_positions", "_values")

    def __init__(self, positions: dict[str, int], values: tuple[str, ...]):
        self._positions, self._values = positions, values

    def __getitem__(self, key: str) -> str:
        return self._values[self._positions[key]]

    def __iter__(self):
        return iter(self._positions)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        return f"Digests({dict(self)!r})"
