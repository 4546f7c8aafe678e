"""What a results folder trusts of its own files: run-file attributes under a digest, an index that is not
believed over the files, a manifest under a digest, paths that stay inside the folder, derived files
checked against their inputs. Each test damages a copy of one complete folder as a fault would."""

from __future__ import annotations

import json
import os
import re
import shutil
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from angio_sweep.api import open_sweep
from angio_sweep.cli import main as cli
from angio_sweep.sweep import index as index_module
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.folder import MANIFEST, CorruptRunWarning, read_manifest
from angio_sweep.sweep.index import INDEX, RunIndex
from angio_sweep.sweep.integrity import ATTRS_DIGEST, UNVERIFIED, dataset_digest, digest_state
from angio_sweep.sweep.runfile import check_run, encoding_for, inspect_run, read_run, run_path, write_netcdf
from angio_sweep.sweep.runner import SweepOptions, run_sweep

TINY = """
[experiment]
name = "tiny"
scene = "tumour"
[grid]
shape = [16, 16]
[time]
t_end = 0.04
[output]
field_interval = 0.02
cell_interval = 0.02
[[sweep.axes]]
name = "mu"
key = "params.mu"
values = [1.0, 10.0, 100.0]
"""


@pytest.fixture(scope="module")
def complete(tmp_path_factory):
    """A complete 3-run sweep folder, computed once; tests copy it (times kept: the index stays valid)."""
    base = tmp_path_factory.mktemp("trusted")
    path = base / "tiny.toml"
    path.write_text(TINY)
    run_sweep(load_experiment(path), SweepOptions(out_dir=base / "out", mode="serial", quiet=True))
    return path, base / "out"


@pytest.fixture
def copy(complete, tmp_path) -> tuple[Path, Path]:
    path, folder = complete
    shutil.copytree(folder, tmp_path / "out")
    return path, tmp_path / "out"


def rids(folder: Path) -> list[str]:
    return [r["run_id"] for r in read_manifest(folder)["runs"]]


def run_cli(path, folder) -> int:
    return cli.main(["run", str(path), "--out", str(folder), "--serial"])


def flip_at(path: Path, offset: int, keep_times: bool = False) -> None:
    st = path.stat()
    with open(path, "r+b") as fh:
        fh.seek(offset)
        byte = fh.read(1)[0]
        fh.seek(offset)
        fh.write(bytes([byte ^ 0xFF]))
    if keep_times:
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def flip_data_byte(path: Path, variable: str = "f", keep_times: bool = False) -> None:
    with h5py.File(path, "r") as h5:
        info = h5[variable].id.get_chunk_info(0)
    flip_at(path, info.byte_offset + info.size // 2, keep_times)


# --- 1. run files: attributes under a digest ---------------------------------------------------


def test_every_run_file_carries_the_digest_of_its_attributes_and_reads_back_verified(complete):
    _, folder = complete
    for rid in rids(folder):
        ds = read_run(run_path(folder, rid))
        assert ds.attrs[ATTRS_DIGEST] == dataset_digest(ds)
        assert digest_state(ds) == ("verified", None)
        assert "integrity" not in check_run(run_path(folder, rid))


def edit_attribute(path: Path, name: str, edit) -> None:
    """Rewrite a global attribute in place as a tool would (HDF5's own header checksums then match)."""
    with h5py.File(path, "r+") as h5:
        value = h5.attrs[name]
        h5.attrs[name] = edit(value.decode() if isinstance(value, bytes) else value)


def test_a_changed_attribute_value_is_corrupt_and_recomputed(copy, capsys):
    """One digit of the stored experiment text, rewritten as a tool would: the file is corrupt."""
    path, folder = copy
    bad = run_path(folder, rids(folder)[0])
    edit_attribute(bad, "experiment_file_text", lambda text: text.replace("0.02", "0.03", 1))
    state = check_run(bad)
    assert state["status"] == "corrupt" and ATTRS_DIGEST in state["corrupt_reason"]

    assert cli.main(["status", str(folder)]) == 0
    assert re.search(rf"corrupt\s+{bad.stem}\s+mu=1.0\s+its attributes do not match", capsys.readouterr().out)
    assert run_cli(path, folder) == 0
    assert f"corrupt result {bad.name}" in capsys.readouterr().out
    assert check_run(bad)["status"] == "completed"
    assert read_run(bad).attrs["experiment_file_text"] == TINY


def _flip_attribute_header(path: Path) -> None:
    """A flipped byte in the attribute messages: netCDF's "Can't open HDF5 attribute" (an AttributeError)."""
    data = path.read_bytes()
    flip_at(path, data.index(b"wall_time") - 20)


def test_an_unreadable_attribute_is_corrupt_in_status_run_open_sweep_and_plot(copy, capsys):
    path, folder = copy
    bad = run_path(folder, rids(folder)[1])
    _flip_attribute_header(bad)
    state = check_run(bad)
    assert state["status"] == "corrupt" and "Can't open HDF5 attribute" in state["corrupt_reason"]

    assert cli.main(["status", str(folder)]) == 0
    assert re.search(rf"corrupt\s+{bad.stem}\s+mu=10.0\s+not a readable netCDF file", capsys.readouterr().out)

    with pytest.warns(CorruptRunWarning, match=re.escape(str(bad))):
        ds = open_sweep(folder)
    assert ds["status"].values.tolist() == ["completed", "missing", "completed"]
    assert np.isnan(ds["f"].isel(mu=1).values).all() and not np.isnan(ds["f"].isel(mu=0).values).any()

    figures = folder.parent / "figs"
    assert cli.main(["plot", str(folder), "--kind", "metric", "--out", str(figures)]) == 0
    assert str(bad) in capsys.readouterr().err

    assert run_cli(path, folder) == 0
    assert f"corrupt result {bad.name}" in capsys.readouterr().out
    assert check_run(bad)["status"] == "completed"


def test_a_file_written_before_digests_is_unverified_not_corrupt(copy, capsys):
    _, folder = copy
    old = run_path(folder, rids(folder)[2])
    ds = read_run(old)
    del ds.attrs[ATTRS_DIGEST]
    old.unlink()
    write_netcdf(ds, old, encoding_for(ds))  # as angio-sweep 0.5 wrote it
    state = check_run(old)
    assert state["status"] == "completed" and state["integrity"] == UNVERIFIED
    assert cli.main(["status", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "3 completed" in out and "1 result file without an attribute digest" in out
    with warnings.catch_warnings():
        warnings.simplefilter("error", CorruptRunWarning)
        assert open_sweep(folder)["status"].values.tolist() == ["completed"] * 3


def test_data_variables_read_back_bitwise_with_the_digest(complete, tmp_path):
    """The digest is an attribute: every data variable is stored as before, bit for bit."""
    _, folder = complete
    ds = read_run(run_path(folder, rids(folder)[0]))
    plain = ds.copy()
    del plain.attrs[ATTRS_DIGEST]
    write_netcdf(plain, tmp_path / "plain.nc", encoding_for(plain))
    with h5py.File(run_path(folder, rids(folder)[0]), "r") as signed, h5py.File(tmp_path / "plain.nc", "r") as bare:
        for name in ("f", "position", "step", "time"):
            assert signed[name][...].tobytes() == bare[name][...].tobytes(), name


# --- 2. the index is not believed over the files ----------------------------------------------------


def test_bit_rot_that_keeps_size_and_mtime_found_by_status_verify_is_recomputed_by_run(copy, capsys):
    path, folder = copy
    bad = run_path(folder, rids(folder)[0])
    flip_data_byte(bad, keep_times=True)
    assert cli.main(["status", str(folder), "--verify"]) == 0
    out = capsys.readouterr().out
    assert "2 completed, 0 failed, 0 running, 0 missing, 1 corrupt" in out
    assert f"{bad.name}: the index said completed, the file is corrupt" in out

    assert run_cli(path, folder) == 0
    out = capsys.readouterr().out
    assert f"corrupt result {bad.name}" in out and "2 already there; 1 to run serially" in out
    assert check_run(bad)["status"] == "completed"


def _forge(folder: Path, rid: str, recheck: bool, **status) -> None:
    """Append an index line for ``rid`` that says ``status`` (its check recomputed, or left stale)."""
    lines = (folder / INDEX).read_text().splitlines()
    line = json.loads(next(line for line in reversed(lines) if json.loads(line)["run_id"] == rid))
    line["status"].update(status)
    if recheck:
        line.pop("check")
        line["check"] = index_module._check(line)
    with open(folder / INDEX, "a") as fh:
        fh.write(json.dumps(line, separators=(",", ":")) + "\n")


def test_a_forged_index_line_is_ignored_and_the_index_rebuilt(copy, capsys):
    path, folder = copy
    first, second, _ = rids(folder)
    true_wall_time = float(read_run(run_path(folder, second)).attrs["wall_time"])
    _forge(folder, first, recheck=False, status="failed", failure_reason="forged")
    _forge(folder, second, recheck=False, wall_time=12345.0)
    ds = open_sweep(folder)
    assert ds["status"].values.tolist() == ["completed"] * 3
    assert float(ds["wall_time"].isel(mu=1)) == true_wall_time
    assert "forged" not in (folder / INDEX).read_text()  # rebuilt by the reader that found the lines
    assert RunIndex(folder).rejected == 0

    _forge(folder, first, recheck=False, status="failed")
    assert run_cli(path, folder) == 0
    assert "3 already there" in capsys.readouterr().out
    assert RunIndex(folder).rejected == 0


def test_a_forged_line_with_a_valid_check_is_found_by_status_verify(copy, capsys):
    _, folder = copy
    first, second, _ = rids(folder)
    _forge(folder, first, recheck=True, status="failed", failure_reason="forged", failure_step=3)
    _forge(folder, second, recheck=True, wall_time=12345.0)
    assert cli.main(["status", str(folder), "--verify"]) == 0
    out = capsys.readouterr().out
    assert "3 completed, 0 failed" in out
    assert re.search(rf"{first}.nc: the index disagreed with the file on failure_reason, failure_step, status", out)
    assert f"{second}.nc: the index disagreed with the file on wall_time" in out
    assert "12345" not in (folder / INDEX).read_text()
    assert open_sweep(folder)["status"].values.tolist() == ["completed"] * 3


def test_an_index_of_the_previous_format_is_read_again_from_the_files(copy):
    _, folder = copy
    lines = [json.loads(line) for line in (folder / INDEX).read_text().splitlines()]
    for line in lines:
        line["v"], line["status"]["status"] = 1, "failed"
        line.pop("check")
    (folder / INDEX).write_text("".join(json.dumps(line) + "\n" for line in lines))
    assert open_sweep(folder)["status"].values.tolist() == ["completed"] * 3
    assert inspect_run(run_path(folder, rids(folder)[0]), verify=False)[0]["status"] == "completed"


# --- 3. sweep.json under a digest ------------------------------------------------------------------

MORRIS = """
[experiment]
name = "design"
scene = "tumour"
seed = 3
[grid]
shape = [16, 16]
[time]
t_end = 0.004
[sweep]
design = "morris"
samples = 6
[[sweep.ranges]]
key = "params.a1"
bounds = [0.0, 2.0]
[[sweep.ranges]]
key = "params.a2"
bounds = [0.0, 10.0]
"""


def edit_manifest(folder: Path, edit) -> None:
    """Change sweep.json as a hand or a flipped digit would (valid JSON, its digest left as it was)."""
    manifest = json.loads((folder / MANIFEST).read_text())
    edit(manifest)
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1))


def test_a_changed_digit_in_a_design_row_is_refused_naming_the_manifest(tmp_path, capsys):
    from angio_sweep.sweep.folder import build_manifest

    path = tmp_path / "design.toml"
    path.write_text(MORRIS)
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / MANIFEST).write_text(json.dumps(build_manifest(load_experiment(path)), indent=1))
    first = read_manifest(folder)["design"]["rows"][0][0]

    def change(manifest):
        manifest["design"]["rows"][0][0] = first + 0.5

    edit_manifest(folder, change)
    with pytest.raises(ValueError, match=re.escape(f"{folder / MANIFEST}: its content does not match its 'digest'")):
        read_manifest(folder)
    assert cli.main(["sensitivity", str(folder)]) == 2
    err = capsys.readouterr().err
    assert f"{folder / MANIFEST}: its content does not match" in err and "Traceback" not in err


def test_a_changed_axis_label_is_refused_and_run_writes_the_manifest_again(copy, capsys):
    path, folder = copy

    def relabel(manifest):
        manifest["axes"][0]["labels"][1] = 18.0

    edit_manifest(folder, relabel)
    with pytest.raises(ValueError, match=re.escape(str(folder / MANIFEST))):
        open_sweep(folder)
    assert cli.main(["plot", str(folder), "--kind", "metric", "--out", str(folder.parent / "figs")]) == 2
    assert cli.main(["status", str(folder)]) == 2
    assert f"{folder / MANIFEST}: its content does not match" in capsys.readouterr().err
    assert run_cli(path, folder) == 0
    assert open_sweep(folder)["mu"].values.tolist() == [1.0, 10.0, 100.0]


def test_a_manifest_written_before_digests_is_read_as_before(copy):
    _, folder = copy
    edit_manifest(folder, lambda manifest: manifest.pop("digest"))
    assert read_manifest(folder)["dims"] == ["mu"]


# --- 4. nothing read or written outside the folder -------------------------------------------------


@pytest.mark.parametrize("name", ["runlog.jsonl", "index.jsonl", ".locks"])
def test_a_symlink_planted_in_the_folder_is_refused_and_its_target_untouched(copy, capsys, name):
    path, folder = copy
    outside = folder.parent / "elsewhere"
    outside.mkdir()
    target = outside / ("dir" if name == ".locks" else "file")
    if name == ".locks":
        target.mkdir()
    else:
        target.write_text("outside\n")
    link = folder / name
    if link.is_dir():
        shutil.rmtree(link)
    else:
        link.unlink(missing_ok=True)
    link.symlink_to(target)
    run_path(folder, rids(folder)[0]).unlink()  # a run to compute: the runner writes the log, index and a lock
    assert run_cli(path, folder) == 2
    err = capsys.readouterr().err
    assert f"{link}: a symbolic link inside the results folder" in err and "Traceback" not in err
    assert (list(target.iterdir()) == []) if name == ".locks" else target.read_text() == "outside\n"


def test_a_symlinked_run_file_is_corrupt_and_replaced_by_a_file(copy, capsys):
    path, folder = copy
    victim = run_path(folder, rids(folder)[0])
    outside = folder.parent / "outside.nc"
    shutil.move(victim, outside)
    before = outside.read_bytes()
    victim.symlink_to(outside)
    assert check_run(victim)["status"] == "corrupt"
    assert run_cli(path, folder) == 0
    assert not victim.is_symlink() and check_run(victim)["status"] == "completed"
    assert outside.read_bytes() == before


def test_a_symlinked_figures_or_analysis_folder_is_refused(copy, capsys):
    _, folder = copy
    outside = folder.parent / "elsewhere"
    outside.mkdir()
    (folder / "figures").symlink_to(outside)
    assert cli.main(["plot", str(folder), "--kind", "metric"]) == 2
    assert f"{folder / 'figures'}: a symbolic link" in capsys.readouterr().err
    (folder / "figures").unlink()
    (folder / "analysis").symlink_to(outside)
    assert cli.main(["plot", str(folder), "--kind", "metric", "--out", str(folder.parent / "figs")]) == 2
    assert f"{folder / 'analysis'}: a symbolic link" in capsys.readouterr().err
    assert list(outside.iterdir()) == []


def test_inside_folder_refuses_names_that_leave_it(tmp_path):
    from angio_sweep.sweep.integrity import OutsideFolderError, inside_folder

    assert inside_folder(tmp_path, "analysis", "sensitivity.nc") == tmp_path / "analysis" / "sensitivity.nc"
    assert inside_folder(tmp_path, "analysis", "") == tmp_path / "analysis"
    for name in ("../x", "/etc/passwd", "a/../../x", ".."):
        with pytest.raises(OutsideFolderError, match="not a name inside the results folder"):
            inside_folder(tmp_path, name)


# --- 5. derived files ----------------------------------------------------------------------------------


def test_a_truncated_metrics_cache_is_rebuilt(copy):
    from angio_sweep.analysis.metrics import CACHE_NAME, cached_metrics

    _, folder = copy
    first = cached_metrics(folder)
    cache = folder / "analysis" / CACHE_NAME
    with open(cache, "r+b") as fh:
        fh.truncate(cache.stat().st_size // 2)
    again = cached_metrics(folder)
    assert again.identical(first)
    assert read_run(cache).identical(first)


def test_a_table_holding_netcdfs_fill_value_is_an_error_naming_it(tmp_path):
    import xarray as xr

    from angio_sweep.sweep.derived import read_table
    from angio_sweep.sweep.integrity import CorruptFileError
    from angio_sweep.sweep.runfile import write_run

    path = write_run(xr.Dataset({"mu_star": ("metric", [0.5, 9.969209968386869e36])}), tmp_path / "sensitivity.nc")
    with pytest.raises(CorruptFileError, match=re.escape(f"{path}: variable 'mu_star' holds netCDF's fill value")):
        read_table(path)


def test_stale_temporaries_of_killed_writers_are_removed_on_the_next_run_a_live_writers_kept(copy):
    path, folder = copy
    (folder / "analysis").mkdir(exist_ok=True)
    old = 1_000_000_000
    dead = [folder / "analysis" / ".explore.nc.tmp-999999999-00aa", folder / ".sweep.json.tmp-999999999-00bb"]
    live = folder / "analysis" / f".explore.nc.tmp-{os.getpid()}-00cc"  # this process: a live writer
    fresh = folder / ".sweep.json.tmp-999999998-00dd"  # a second old: maybe another host's live writer
    run_file = folder / f".{rids(folder)[0]}.nc.tmp-999999999-00ee"  # a run's: removed under its lock, by triage
    for tmp in (*dead, live, fresh, run_file):
        tmp.write_bytes(b"partial")
    for tmp in (*dead, live, run_file):
        os.utime(tmp, (old, old))
    assert run_cli(path, folder) == 0
    assert [p.exists() for p in (*dead, live, fresh, run_file)] == [False, False, True, True, True]


def test_a_figure_file_planted_as_a_symlink_is_replaced_not_written_through(copy, capsys):
    _, folder = copy
    assert cli.main(["plot", str(folder), "--kind", "metric"]) == 0
    written = [Path(p) for p in capsys.readouterr().out.split()]
    outside = folder.parent / "outside.png"
    outside.write_bytes(b"outside")
    for path in written:
        path.unlink()
        path.symlink_to(outside)
    assert cli.main(["plot", str(folder), "--kind", "metric"]) == 0
    assert outside.read_bytes() == b"outside"
    assert all(p.is_file() and not p.is_symlink() for p in written)


@pytest.mark.parametrize("kind", ["facets", "snapshots"])
def test_plot_refuses_a_run_whose_data_was_damaged_after_indexing_naming_it(copy, capsys, kind):
    _, folder = copy
    bad = run_path(folder, rids(folder)[0])
    flip_data_byte(bad, keep_times=True)  # the index still says completed
    assert cli.main(["plot", str(folder), "--kind", kind, "--out", str(folder.parent / "figs")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: its data does not read back" in err and "Traceback" not in err
