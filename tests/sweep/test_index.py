"""The run index (index.jsonl): written with the runs and consistent with the files; a missing, stale or
garbled index is rebuilt with the same answers; a run file changed behind its back is noticed; open_sweep
from it equals the path that opens every file, and opens nothing until data is computed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import xarray as xr
from conftest import experiment_text

from angio_sweep.api import open_sweep
from angio_sweep.cli import main as cli
from angio_sweep.simulation import simulate
from angio_sweep.sweep import folder as sweep_folder
from angio_sweep.sweep import index as index_module
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.folder import read_manifest
from angio_sweep.sweep.index import INDEX, RunIndex, describe
from angio_sweep.sweep.runfile import read_run, read_status, run_path
from angio_sweep.sweep.runner import SweepOptions, run_sweep
from angio_sweep.sweep.status import sweep_states

SIX = experiment_text(
    "six",
    t_end=0.04,
    field_interval=0.02,
    cell_interval=0.02,
    replicates=2,
    axes=(("mu", "params.mu", [1.0, 10.0, 100.0]),),
)


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A complete 6-run sweep folder, computed once; tests copy it (times kept: the index stays valid)."""
    base = tmp_path_factory.mktemp("indexed")
    path = base / "six.toml"
    path.write_text(SIX)
    run_sweep(load_experiment(path), SweepOptions(out_dir=base / "out", mode="serial", quiet=True))
    return path, base / "out"


@pytest.fixture
def folder(done, tmp_path):
    shutil.copytree(done[1], tmp_path / "out")
    return tmp_path / "out"


def flip_byte_in(path: Path, variable: str) -> None:
    """Flip one byte in the middle of ``variable``'s first stored chunk (as tests/sweep/test_integrity.py)."""
    with h5py.File(path, "r") as h5:
        info = h5[variable].id.get_chunk_info(0)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + info.size // 2)
        byte = fh.read(1)
        fh.seek(-1, 1)
        fh.write(bytes([byte[0] ^ 0xFF]))


def rids(folder: Path) -> list[str]:
    return [r["run_id"] for r in read_manifest(folder)["runs"]]


def lines(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / INDEX).read_text().splitlines()]


def states(folder: Path) -> dict:
    return {
        rid: (s["state"], s.get("failure_reason", ""), s.get("wall_time"))
        for rid, s in sweep_states(folder, read_manifest(folder)["runs"], verify=True).items()
    }


def without_index(fn):
    """``fn()`` as before the index: every file read."""
    index_module.ENABLED = False
    try:
        return fn()
    finally:
        index_module.ENABLED = True


def test_the_runner_indexes_each_run_as_its_file_reads_back(folder):
    entries = {e["run_id"]: e for e in lines(folder)}
    assert sorted(entries) == sorted(rids(folder))
    index = RunIndex(folder)
    for rid in rids(folder):
        entry = index.entry(rid)
        assert entry is not None and entry["verified"]  # written by the runner from the data in memory
        back = describe(read_run(run_path(folder, rid)))  # what a reader computes from the file
        assert back["layout"] == entry["layout"]
        assert {k: v for k, v in back["attrs"].items() if not v.startswith("nan-")} == {
            k: v for k, v in entry["attrs"].items() if not v.startswith("nan-")
        }
        file_status = read_status(run_path(folder, rid))
        assert {k: file_status[k] for k in entry["status"]} == entry["status"]


def test_status_and_resume_answer_from_the_index_without_opening_files(folder, done, monkeypatch):
    before = states(folder)
    monkeypatch.setattr(index_module, "inspect_run", lambda *a, **k: pytest.fail("opened a run file"))
    monkeypatch.setattr(simulate, "run", lambda *a, **k: pytest.fail("recomputed a finished run"))
    assert states(folder) == before
    result = run_sweep(load_experiment(done[0]), SweepOptions(out_dir=folder, mode="serial", quiet=True))
    assert all(o.skipped for o in result.outcomes) and len(result.outcomes) == 6


@pytest.mark.parametrize("damage", ["deleted", "garbled", "stale", "cut"])
def test_a_missing_stale_or_garbled_index_is_rebuilt_with_the_same_answers(folder, done, damage, monkeypatch):
    before, opened = states(folder), without_index(lambda: open_sweep(folder).load())
    path = folder / INDEX
    if damage == "deleted":
        path.unlink()
    elif damage == "garbled":
        path.write_bytes(b'\x00\xffnot json\n{"v": 1}\n')
    elif damage == "stale":  # entries of other file versions: a wrong status, and a wrong signature
        path.write_text(
            "".join(
                json.dumps({**e, "sig": [1, 2], "status": {**e["status"], "status": "failed"}}) + "\n"
                for e in lines(folder)
            )
        )
    else:  # a writer killed mid-line
        text = path.read_text()
        path.write_text(text[: len(text) // 2])
    assert states(folder) == before
    xr.testing.assert_identical(open_sweep(folder).load(), opened)
    index = RunIndex(folder)
    assert all(index.entry(rid) is not None for rid in rids(folder))  # rebuilt
    monkeypatch.setattr(simulate, "run", lambda *a, **k: pytest.fail("recomputed a finished run"))
    result = run_sweep(load_experiment(done[0]), SweepOptions(out_dir=folder, mode="serial", quiet=True))
    assert all(o.skipped for o in result.outcomes)


def test_a_run_file_changed_or_deleted_after_indexing_is_noticed(folder, done, capsys):
    first, second, third = rids(folder)[:3]
    flip_byte_in(run_path(folder, first), "f")  # damaged in place: same size, new mtime
    run_path(folder, second).unlink()
    shutil.copyfile(run_path(folder, third), folder / "elsewhere.nc")
    run_path(folder, third).write_bytes(b"")  # truncated to nothing
    got = states(folder)
    assert got[first][0] == "corrupt" and got[third][0] == "corrupt" and got[second][0] == "missing"
    assert cli.main(["status", str(folder)]) == 0
    assert "3 completed, 0 failed, 0 running, 1 missing, 2 corrupt" in capsys.readouterr().out
    ds = open_sweep(folder)
    assert list(ds.status.values.ravel()).count("missing") == 2  # as before: attributes only, damage shows on load
    result = run_sweep(load_experiment(done[0]), SweepOptions(out_dir=folder, mode="serial", quiet=True))
    assert sorted(o.run_id for o in result.outcomes if not o.skipped) == sorted([first, second, third])
    assert all(RunIndex(folder).entry(rid) is not None for rid in rids(folder))


def test_status_verify_reads_every_file_even_when_indexed(folder, monkeypatch):
    calls = []
    real = index_module.inspect_run
    monkeypatch.setattr(index_module, "inspect_run", lambda *a, **k: calls.append(a[0]) or real(*a, **k))
    assert cli.main(["status", str(folder)]) == 0 and calls == []
    assert cli.main(["status", str(folder), "--verify"]) == 0 and len(calls) == 6


def test_a_run_killed_between_its_file_and_its_index_line_is_indexed_not_recomputed(folder, done, monkeypatch):
    """kill -9 after the rename, before the index line: a file the index does not know."""
    entries = lines(folder)
    (folder / INDEX).write_text("".join(json.dumps(e) + "\n" for e in entries[:-2]))
    monkeypatch.setattr(simulate, "run", lambda *a, **k: pytest.fail("recomputed a finished run"))
    result = run_sweep(load_experiment(done[0]), SweepOptions(out_dir=folder, mode="serial", quiet=True))
    assert all(o.skipped for o in result.outcomes)
    assert sorted(e["run_id"] for e in lines(folder)) == sorted(rids(folder))


def test_open_sweep_from_the_index_equals_opening_every_file_and_reads_nothing_until_computed(folder, monkeypatch):
    run_path(folder, rids(folder)[2]).unlink()  # a missing run among them
    reads = []
    real = sweep_folder._read_block
    monkeypatch.setattr(sweep_folder, "_read_block", lambda *a: reads.append(a[0]) or real(*a))
    lazy = open_sweep(folder)
    assert reads == [] and lazy.f.chunks is not None
    assert float(lazy.f.isel(mu=0, seed=0, time=-1).mean()) > 0 and len(set(reads)) == 1  # one file read
    old = without_index(lambda: open_sweep(folder))
    xr.testing.assert_identical(lazy.load(), old.load())
    assert list(lazy.status.values.ravel()).count("missing") == 1
    assert np.isnan(lazy.f.values[np.asarray(lazy.status.values) == "missing"]).all()


def test_open_sweep_keeps_no_graph_per_run(folder):
    """Each stacked variable is one dask array over the run files (dask.array.from_array): a layer holding the
    array object and a blockwise layer whose blocks are made only when computed, whatever the number of runs."""
    lazy = open_sweep(folder)
    for name in ("f", "mass", "step", "position"):
        layers = list(lazy[name].data.dask.layers.values())
        materialized = [layer for layer in layers if layer.is_materialized()]
        assert len(layers) == 2 and len(materialized) == 1 and len(materialized[0]) == 1, name
    stacks = {
        id(layer[key].paths)
        for name in lazy.data_vars
        if lazy[name].chunks
        for layer in lazy[name].data.dask.layers.values()
        if layer.is_materialized()
        for key in layer
    }
    assert len(stacks) == 1  # every variable reads the one array of paths


def test_index_entries_are_compact_and_read_as_written(folder):
    index = RunIndex(folder)
    first, second = (index.entries[rid] for rid in rids(folder)[:2])
    assert isinstance(first["attrs"], index_module.Digests)
    assert first["attrs"]._positions is second["attrs"]._positions  # the names: shared by the runs
    assert first["attrs"]["Conventions"] is second["attrs"]["Conventions"]  # equal digests: one string
    written = {e["run_id"]: e for e in lines(folder)}
    for rid, entry in index.entries.items():
        assert dict(entry["attrs"]) == written[rid]["attrs"] and list(entry["attrs"]) == list(written[rid]["attrs"])
        assert entry["status"] == written[rid]["status"] and list(entry["sig"]) == written[rid]["sig"]
    index.compact()  # written back as plain JSON objects
    assert {e["run_id"]: e for e in lines(folder)} == written


def test_runs_of_different_layouts_are_aligned_as_before(tmp_path):
    text = SIX.replace("replicates = 2", "").replace(
        'name = "mu"\nkey = "params.mu"\nvalues = [1.0, 10.0, 100.0]',
        'name = "t_end"\nkey = "time.t_end"\nvalues = [0.02, 0.04]',
    )
    path = tmp_path / "two.toml"
    path.write_text(text)
    run_sweep(load_experiment(path), SweepOptions(out_dir=tmp_path / "out", mode="serial", quiet=True))
    ds = open_sweep(tmp_path / "out")
    xr.testing.assert_identical(ds.load(), without_index(lambda: open_sweep(tmp_path / "out")).load())
    assert ds.sizes["t_end"] == 2 and np.isnan(ds.mass.isel(t_end=0).values).any()  # outer join: fills


def test_compaction_keeps_the_live_entries(folder):
    index = RunIndex(folder)
    for _ in range(20):  # re-indexing every run: dead lines pile up, then the index is rewritten
        index.entries.clear()
        for rid in rids(folder):
            index.status(rid)
        index.flush()
    assert len(lines(folder)) < 6 * 20
    assert all(RunIndex(folder).entry(rid) is not None for rid in rids(folder))
