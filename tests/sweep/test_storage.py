"""storage: run ids are stable and specific; run files are written atomically and read back exactly."""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys

import h5py
import netCDF4
import numpy as np
import pytest
import xarray as xr

import angio_sweep
from angio_sweep.api import resolve_scene
from angio_sweep.simulation.simulate import run
from angio_sweep.sweep import atomic, plan, runfile
from angio_sweep.sweep import folder as sweep_folder
from angio_sweep.sweep.plan import run_id
from angio_sweep.sweep.runfile import read_run, write_run

TINY = {
    "grid": {"shape": [16, 16]},
    "time": {"t_end": 0.02},
    "output": {"field_interval": 0.01, "cell_interval": 0.01, "fields": ["f", "H"]},
}


@pytest.fixture(scope="module")
def tiny_run() -> xr.Dataset:
    return run(resolve_scene("tumour", **TINY))


def _small_dataset() -> xr.Dataset:
    """A dataset made without simulating: the write-path tests need a file, not a model."""
    return xr.Dataset(
        {"f": (("time", "x"), np.ones((2, 4)))}, coords={"time": [0.0, 1.0]}, attrs={"status": "completed"}
    )


def _listing(folder) -> dict[str, tuple[int, int]]:
    return {p.name: (p.stat().st_mtime_ns, p.stat().st_size) for p in folder.iterdir()}


# --- round trip ----------------------------------------------------------------------


def test_round_trip_is_identical(tiny_run, tmp_path):
    path = write_run(tiny_run, tmp_path / "run.nc")
    back = read_run(path)
    xr.testing.assert_identical(back, tiny_run)
    for name, var in tiny_run.variables.items():
        if var.dtype.kind == "U":  # stored as UTF-8 characters, read back as Python strings
            assert back[name].dtype == object and back[name].values.tolist() == var.values.tolist(), name
        else:
            assert back[name].dtype == var.dtype, name


def test_float32_stays_float32(tmp_path):
    ds = xr.Dataset({"g": (("t", "x"), np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4))})
    back = read_run(write_run(ds, tmp_path / "g.nc"))
    assert back.g.dtype == np.float32
    np.testing.assert_array_equal(back.g.values, ds.g.values)


def test_floats_are_compressed_and_chunked_by_snapshot(tiny_run, tmp_path):
    path = write_run(tiny_run, tmp_path / "run.nc")
    with runfile.open_run(path) as ds:
        enc = ds.f.encoding
        assert (enc["zlib"], enc["shuffle"], enc["complevel"]) == (True, True, 4)
        assert enc["chunksizes"][1:] == ds.f.shape[1:]  # a chunk holds whole snapshots
        assert "_FillValue" not in ds.f.attrs


def test_strings_are_fixed_width_characters(tiny_run, tmp_path):
    path = write_run(tiny_run, tmp_path / "run.nc")
    with netCDF4.Dataset(path) as nc:
        assert nc["axis"].dtype == np.dtype("S1") and nc["axis"].shape == (2, 1)


def test_reading_a_run_beside_a_lazily_open_one_does_not_crash(tiny_run, tmp_path):
    """HDF5 segfaulted here with variable-length strings (a subprocess, so that a crash fails only this test)."""
    path = write_run(tiny_run, tmp_path / "run.nc")
    code = (
        "import sys, xarray as xr; from angio_sweep.sweep.runfile import read_run; p = sys.argv[1]; "
        "lazy = xr.open_dataset(p, engine='netcdf4', chunks={}); read_run(p); "
        "again = xr.open_dataset(p, engine='netcdf4', chunks={}); print(float(again.f.mean()))"
    )
    done = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]


def test_large_snapshots_get_one_per_chunk():
    var = xr.Variable(("time", "x", "y"), np.zeros((5, 512, 512)))
    assert runfile._chunks(var) == (1, 512, 512)
    small = xr.Variable(("cell_time", "cell", "axis"), np.zeros((300, 20, 2)))
    assert runfile._chunks(small) == (300, 20, 2)


def test_read_run_leaves_the_file_closed(tiny_run, tmp_path):
    path = write_run(tiny_run, tmp_path / "run.nc")
    back = read_run(path)
    netCDF4.Dataset(path, "a").close()  # HDF5 refuses to open for writing a file this process still reads
    path.unlink()
    assert float(back.f.isel(time=0).mean()) == 1.0  # the data is in memory


# --- the writer: the file xarray's to_netcdf writes ----------------------------------------------

# netCDF-C's own bookkeeping attributes, invisible through netCDF: their creation order follows the order in which
# netCDF-C defined things (xarray's to_netcdf defines and writes one variable at a time, write_netcdf defines all
# first), so they are compared as sets; every other attribute is compared in order, with its HDF5 type.
_HIDDEN = {"_Netcdf4Dimid", "_Netcdf4Coordinates", "DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME", "_NCProperties"}


def _hdf5_contents(path, scale_ids_only: bool = False) -> dict:
    """Every HDF5 object of a file: type, shape, chunks, filters (incl. the Fletcher-32 checksum), fill value,
    layout, data, and attributes (HDF5 type, shape, value; dimension-scale references by the name they point to).

    ``scale_ids_only``: leave out ``_Netcdf4Dimid`` on datasets that are no dimension scale, where netCDF-C
    reads no dimension id. to_netcdf's one-variable-at-a-time writing leaves one there on some variables (those
    defined before a coordinate variable replaced the dimension's placeholder scale), depending on the order
    of the variables; in run files both writers leave the same ones (``test_run_files_are_...``)."""
    out = {}
    with h5py.File(path, "r") as h5:

        def attrs_of(obj):
            shown, hidden = [], set()
            for key in obj.attrs:
                value = obj.attrs[key]
                if key == "DIMENSION_LIST":
                    value = [[h5[ref].name for ref in refs] for refs in value]
                elif key == "REFERENCE_LIST":
                    value = [(h5[ref].name, int(i)) for ref, i in value]
                elif isinstance(value, np.ndarray):
                    value = (value.dtype.str, value.shape, value.tolist())
                item = (key, str(obj.attrs.get_id(key).dtype), obj.attrs.get_id(key).shape, repr(value))
                (hidden.add if key in _HIDDEN else shown.append)(item)
            return shown, hidden

        out["/"] = attrs_of(h5)

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                shown, hidden = attrs_of(obj)
                if scale_ids_only and obj.attrs.get("CLASS") != b"DIMENSION_SCALE":
                    hidden = {item for item in hidden if item[0] != "_Netcdf4Dimid"}
                out[name] = (
                    str(obj.dtype),
                    obj.shape,
                    obj.chunks,
                    obj.compression,
                    obj.compression_opts,
                    obj.shuffle,
                    obj.fletcher32,
                    repr(obj.fillvalue),
                    obj.id.get_create_plist().get_layout(),
                    repr(obj[()].tolist()) if obj.size else "empty",
                    (shown, hidden),
                )
            else:
                out[name] = attrs_of(obj)

        h5.visititems(visit)
    return out


def _netcdf_contents(path) -> dict:
    """What netCDF shows of a file, in its order: dimensions, attributes, variables with their types,
    dimensions, chunking, filters, byte order, attributes and raw (unmasked) data."""
    with netCDF4.Dataset(path) as nc:
        variables = []
        for name, var in nc.variables.items():
            var.set_auto_maskandscale(False)
            var.set_auto_chartostring(False)
            variables.append(
                (
                    name,
                    str(var.dtype),
                    var.dimensions,
                    var.chunking(),
                    var.filters(),
                    var.endian(),
                    [(k, repr(var.getncattr(k))) for k in var.ncattrs()],
                    repr(var[...].tolist()),
                )
            )
        return {
            "model": nc.data_model,
            "dims": [(d.name, d.size, d.isunlimited()) for d in nc.dimensions.values()],
            "attrs": [(k, repr(nc.getncattr(k))) for k in nc.ncattrs()],
            "variables": variables,
        }


def _same_file_as_to_netcdf(ds: xr.Dataset, tmp_path, scale_ids_only: bool = False) -> None:
    old, new = tmp_path / "to_netcdf.nc", tmp_path / "write_run.nc"
    write_run(ds, new)  # first: it adds the attribute digest to ds, which the reference then writes too
    ds.to_netcdf(old, engine="netcdf4", format="NETCDF4", encoding=runfile.encoding_for(ds))  # the reference
    assert _netcdf_contents(new) == _netcdf_contents(old)
    assert _hdf5_contents(new, scale_ids_only) == _hdf5_contents(old, scale_ids_only)


def _sweep_run() -> xr.Dataset:
    """A run as the sweep runner writes it: with elapsed times and its provenance attributes."""
    from angio_sweep.sweep.compute import compute_run

    config = resolve_scene("tumour", **TINY)
    return compute_run(
        config,
        {
            "run_id": "0123456789abcdef",
            "sweep_dims": "seed",
            "sweep_seed": 0,
            "experiment_name": "tiny",
            "git_dirty": -1,
        },
    )


def test_run_files_are_the_files_to_netcdf_writes(tmp_path):
    ds = _sweep_run()
    _same_file_as_to_netcdf(ds, tmp_path)
    with h5py.File(tmp_path / "write_run.nc", "r") as h5:
        assert h5["f"].fletcher32 and h5["step"].fletcher32 and h5["axis"].fletcher32
        assert h5["f"].compression == "gzip" and h5["f"].chunks == h5["f"].shape  # whole snapshots per chunk
        assert "_FillValue" not in h5["f"].attrs and "_FillValue" not in h5["time"].attrs  # stored as-is
    assert _netcdf_contents(tmp_path / "write_run.nc")["attrs"][0] == ("Conventions", "'CF-1.10'")


# a run file's variables as netCDF shows them (written by angio-sweep 0.2's to_netcdf path and since):
# name: (dimensions, type, zlib, shuffle, fletcher32, attribute names in order)
RUN_FILE_VARIABLES = {
    "f": (("time", "y", "x"), "float64", True, True, True, ["long_name"]),
    "H": (("time", "y", "x"), "float64", True, True, True, ["long_name"]),
    "c": (("y", "x"), "float64", True, True, True, ["long_name", "comment"]),
    "mass": (("time",), "float64", True, True, True, ["long_name", "model_units", "comment"]),
    "energy": (("time",), "float64", True, True, True, ["long_name", "model_units", "comment"]),
    "f_min": (("time",), "float64", True, True, True, ["long_name"]),
    "f_max": (("time",), "float64", True, True, True, ["long_name"]),
    "h_max": (("time",), "float64", True, True, True, ["long_name"]),
    "n_support": (("time",), "float64", True, True, True, ["long_name"]),
    "step": (("time",), "int64", False, False, True, ["long_name"]),
    "position": (("cell_time", "cell", "axis"), "float64", True, True, True, ["long_name", "model_units", "comment"]),
    "polarity": (("cell_time", "cell", "axis"), "float64", True, True, True, ["long_name"]),
    "velocity": (("cell_time", "cell", "axis"), "float64", True, True, True, ["long_name", "model_units", "comment"]),
    "time": (("time",), "float64", True, True, True, ["long_name", "axis", "units", "model_units", "comment"]),
    "cell_time": (
        ("cell_time",),
        "float64",
        True,
        True,
        True,
        ["long_name", "axis", "units", "model_units", "comment"],
    ),
    "cell": (("cell",), "int64", False, False, True, ["long_name"]),
    "axis": (("axis", "string1"), "|S1", False, False, True, ["long_name", "_Encoding"]),
    "x": (("x",), "float64", True, True, True, ["long_name", "axis", "model_units", "comment"]),
    "y": (("y",), "float64", True, True, True, ["long_name", "axis", "model_units", "comment"]),
    "elapsed": (("time",), "float64", True, True, True, ["long_name", "units"]),
    "elapsed_cpu": (("time",), "float64", True, True, True, ["long_name", "units"]),
}


def test_a_run_file_holds_the_variables_and_encodings_readers_expect(tmp_path):
    path = write_run(_sweep_run(), tmp_path / "run.nc")
    with netCDF4.Dataset(path) as nc:
        found = {
            name: (
                v.dimensions,
                str(v.dtype),
                v.filters()["zlib"],
                v.filters()["shuffle"],
                v.filters()["fletcher32"],
                list(v.ncattrs()),
            )
            for name, v in nc.variables.items()
        }
        assert list(found) == list(RUN_FILE_VARIABLES) and found == RUN_FILE_VARIABLES
        assert nc["f"].filters()["complevel"] == 4 and nc["f"].chunking() == list(nc["f"].shape)
        assert nc["step"].chunking() != "contiguous" and nc.data_model == "NETCDF4"
        assert nc.ncattrs()[0] == "Conventions" and {"status", "wall_time", "config_json", "run_id"} <= set(
            nc.ncattrs()
        )


def test_every_kind_of_variable_is_written_as_to_netcdf_writes_it(tmp_path):
    ds = xr.Dataset(
        {
            "f32": (("t", "x"), np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4), {"units": "1"}),
            "big_endian": (("x",), np.arange(4, dtype=">f8")),
            "count": (("t",), np.array([1, 2, 3], dtype=np.int32)),
            "words": (("t",), np.array(["a", "bb", "ccc"])),
            "objects": (("x",), np.array(["α", "b", "", "dd"], dtype=object)),
            "scalar": ((), 2.5),
            "label": ((), "a label"),
            "empty": (("e",), np.zeros(0)),
            "aux": (("t",), np.array([0.5, 1.5, 2.5])),
        },
        coords={"t": ("t", [0.0, 1.0, 2.0], {"axis": "T"}), "x": np.arange(4), "lat": ("x", np.ones(4))},
        attrs={
            "status": "completed",
            "n": 3,
            "ratio": np.float32(0.5),
            "list": [1, 2],
            "names": ["a", "b"],
            "unicode": "µ = 10",
            "blob": b"bytes",
            "nan": np.nan,
        },
    )
    _same_file_as_to_netcdf(ds, tmp_path, scale_ids_only=True)
    xr.testing.assert_identical(read_run(tmp_path / "write_run.nc"), xr.load_dataset(tmp_path / "to_netcdf.nc"))


def test_an_attribute_netcdf_cannot_hold_is_a_clean_error(tmp_path):
    with pytest.raises(TypeError, match="attribute 'flag'"):
        write_run(_small_dataset().assign_attrs(flag=None), tmp_path / "run.nc")
    assert list(tmp_path.iterdir()) == []


# --- atomicity -----------------------------------------------------------------------


def _failing_write(ds, path, *args, **kwargs):
    """Start writing, then fail as a full disk would: a partial file exists when the error comes."""
    with open(path, "wb") as fh:
        fh.write(b"\x89HDF\r\n partial")
    raise OSError(28, "No space left on device")


@pytest.mark.parametrize("existing", [False, True], ids=["new", "existing"])
def test_failed_write_leaves_no_partial_file(tmp_path, monkeypatch, existing):
    target = tmp_path / "run.nc"
    if existing:
        target.write_bytes(b"older complete result")
        os.utime(target, ns=(1_000_000_000, 1_000_000_000))
    before = _listing(tmp_path)
    monkeypatch.setattr(runfile, "write_netcdf", _failing_write)
    with pytest.raises(OSError, match="No space left"):
        write_run(_small_dataset(), target)
    assert _listing(tmp_path) == before  # no temp file, old file (if any) untouched
    if existing:
        assert target.read_bytes() == b"older complete result"


def test_interrupt_after_writing_removes_the_temp_file(tmp_path, monkeypatch):
    def interrupted(path):
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic, "_fsync_path", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_run(_small_dataset(), tmp_path / "run.nc")
    assert list(tmp_path.iterdir()) == []


def test_failed_rename_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "run.nc"
    target.write_bytes(b"old")

    def no_rename(src, dst):
        raise PermissionError("read-only")

    monkeypatch.setattr(atomic.os, "replace", no_rename)
    with pytest.raises(PermissionError):
        write_run(_small_dataset(), target)
    assert [p.name for p in tmp_path.iterdir()] == ["run.nc"]
    assert target.read_bytes() == b"old"


def test_write_replaces_an_older_result(tmp_path):
    target = tmp_path / "sub" / "run.nc"
    target.parent.mkdir()
    target.write_bytes(b"old")
    written = _small_dataset()
    write_run(written, target)
    xr.testing.assert_identical(read_run(target), written)  # with its attribute digest
    assert [p.name for p in target.parent.iterdir()] == ["run.nc"]


# --- run ids -------------------------------------------------------------------------


def test_run_id_is_sha256_of_version_and_canonical_json():
    config = resolve_scene("tumour")
    expected = hashlib.sha256(f"angio-sweep {angio_sweep.__version__}\n{config.to_json()}".encode()).hexdigest()
    assert run_id(config) == expected[:16]
    assert len(run_id(config)) == 16 and int(run_id(config), 16) >= 0


def test_run_id_is_the_same_in_another_process():
    code = (
        "from angio_sweep.api import resolve_scene; from angio_sweep.sweep.plan import run_id; "
        "print(run_id(resolve_scene('tumour', params={'mu': 100.0})))"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == run_id(resolve_scene("tumour", params={"mu": 100.0}))


@pytest.mark.parametrize(
    "change",
    [
        {"params": {"mu": 100.0}},
        {"params": {"M": 0.0}},
        {"seed": 1},
        {"name": "tumour-2"},
        {"grid": {"shape": [128, 256]}},
        {"time": {"dt": 0.001}},
        {"time": {"t_end": 20.0}},
        {"vegf": {"amplitude": 999.0}},
        {"cells": {"count": 19}},
        {"noise": {"kind": "ou"}},
        {"output": {"fields": ["f", "H"]}},
        {"stepper": {"name": "semi-implicit", "cg_rtol": 1e-9}},
    ],
    ids=str,
)
def test_any_change_gives_a_new_id(change):
    assert run_id(resolve_scene("tumour", **change)) != run_id(resolve_scene("tumour"))


def test_a_new_version_gives_a_new_id(monkeypatch):
    config = resolve_scene("tumour")
    before = run_id(config)
    monkeypatch.setattr(plan, "__version__", "999.0")
    assert run_id(config) != before


# --- the layout of a run file: CF-1.10 ---------------------------------------------------------


def test_run_files_follow_cf(tiny_run, tmp_path):
    import cf_xarray  # noqa: F401  (registers ds.cf)

    ds = read_run(write_run(tiny_run, tmp_path / "run.nc"))
    assert ds.attrs["Conventions"] == "CF-1.10"
    assert ds.attrs["title"].startswith("angio-sweep run tumour: scene tumour, seed 0, 16x16 grid")
    assert re.fullmatch(
        rf"\d{{4}}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00 angio-sweep {angio_sweep.__version__} run", ds.attrs["history"]
    )
    axes = ds.cf.axes
    assert axes["X"] == ["x"] and axes["Y"] == ["y"] and sorted(axes["T"]) == ["cell_time", "time"]
    assert ds.f.cf["X"].name == "x" and ds.position.cf["T"].name == "cell_time"
    for name, var in ds.variables.items():
        assert var.attrs.get("long_name"), name
        if name in ("time", "cell_time"):  # CF requires units on a time coordinate: the model's are numbers
            assert var.attrs["units"] == "1"
        elif name in ("elapsed", "elapsed_cpu"):
            assert var.attrs["units"] == "s"
        else:  # dimensionless to CF (the model is nondimensional); the model's unit is in the long_name
            assert "units" not in var.attrs, name
            if "model_units" in var.attrs:
                assert var.attrs["long_name"].endswith(f"[{var.attrs['model_units']}]"), name
    assert ds.x.attrs["long_name"] == "x coordinate (cell centre) [length unit]"
    assert ds.time.attrs["long_name"] == "time of field snapshot, in time units"
    assert ds.x.attrs["model_units"] == "length unit" and "d_core, is 12 length units" in ds.x.attrs["comment"]
    assert ds.velocity.attrs["model_units"] == "length unit/time unit"
    assert ds.mass.attrs["model_units"] == "length unit^2" and ds.time.attrs["model_units"] == "time unit"


def test_fields_are_stored_y_then_x_so_that_plot_puts_x_horizontal(tmp_path):
    """The linear VEGF profile c = 100 x on a 12 x 8 grid: c varies along x, is constant along y."""
    config = resolve_scene("chemotaxis", **{**TINY, "grid": {"shape": [12, 8]}})
    ds = read_run(write_run(run(config), tmp_path / "run.nc"))
    assert ds.f.dims == ("time", "y", "x") and ds.f.shape[1:] == (8, 12) and ds.H.dims == ("time", "y", "x")
    assert ds.c.dims == ("y", "x") and ds.c.shape == (8, 12)
    assert np.all(np.diff(ds.c.values, axis=1) > 0) and np.allclose(np.diff(ds.c.values, axis=0), 0)
    import matplotlib

    matplotlib.use("Agg")
    mesh = ds.f.isel(time=-1).plot()
    # xarray's own labels: the model's unit, never "[1]"
    assert mesh.axes.get_xlabel().replace("\n", " ") == "x coordinate (cell centre) [length unit]"
    assert mesh.axes.get_ylabel().replace("\n", " ") == "y coordinate (cell centre) [length unit]"
    assert "[1]" not in mesh.colorbar.ax.get_ylabel()


def test_open_sweep_keeps_variable_attributes_and_labels_the_sweep_coordinates(tmp_path, experiment_file):
    from angio_sweep.api import open_sweep
    from angio_sweep.sweep.experiment import load_experiment
    from angio_sweep.sweep.runner import SweepOptions, run_sweep

    path = experiment_file(name="attrs", replicates=2, axes=(("mu", "params.mu", [1.0, 10.0]),))
    run_sweep(load_experiment(path), SweepOptions(out_dir=tmp_path / "out", mode="serial", quiet=True))
    ds = open_sweep(tmp_path / "out")
    assert ds.f.attrs["long_name"].startswith("fibronectin f") and "units" not in ds.f.attrs
    assert ds.x.attrs["axis"] == "X" and ds.time.attrs["axis"] == "T"
    assert (
        ds.mu.attrs
        == {
            "long_name": "mu: fibronectin degradation rate by the cells (paper: 1, 10, 100) [1/time unit]",
            "model_units": "1/time unit",
            "comment": ds.mu.attrs["comment"],
        }
        and "1/time unit" in ds.mu.attrs["comment"]
    )
    for name in ("status", "failure_reason", "failure_step", "wall_time", "run_id"):  # open_sweep's own
        assert ds[name].attrs["long_name"], name
    assert ds.wall_time.attrs["units"] == "s"
    assert ds.seed.attrs == {"long_name": "random seed"}
    assert ds.attrs["Conventions"] == "CF-1.10"


@pytest.mark.parametrize(
    "name, keys, long_name",
    [
        ("vegf", ("vegf",), "VEGF profile"),
        ("seed", ("seed",), "random seed"),
        ("M", ("params.M",), "M: mobility of fibronectin; 0 gives the pointwise ODE model [length unit^2/time unit]"),
        ("method", (), "time-stepping method"),
        ("dt", (), "time step [time unit]"),
    ],
)
def test_sweep_coordinate_attrs(name, keys, long_name):
    assert sweep_folder.coordinate_attrs(name, keys)["long_name"] == long_name
