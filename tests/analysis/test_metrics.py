"""metrics: vessel geometry and trajectory statistics on synthetic data with known answers."""

from __future__ import annotations

import os

import numpy as np
import pytest
import xarray as xr

from angio_sweep.analysis import metrics as m
from angio_sweep.sweep.runfile import write_run

N = 200  # grid points per axis: spacing H = 0.25 on the paper's domain
H = 50.0 / N
LENGTH = {"units": "length unit"}


def grid(n: int = N, ny: int | None = None) -> dict[str, xr.DataArray]:
    """Cell-centred coordinates as in dataset.grid_coords: x in [0, 50], y in [-25, 25]."""
    centres = {axis: (np.arange(k) + 0.5) * 50.0 / k for axis, k in (("x", n), ("y", ny or n))}
    return {
        "x": xr.DataArray(centres["x"], dims="x", attrs=LENGTH),
        "y": xr.DataArray(centres["y"] - 25.0, dims="y", attrs=LENGTH),
    }


def field(sdf, n: int = N, times=(0.0,), ny: int | None = None) -> xr.DataArray:
    """f(time, x, y) = 0 inside the shape sdf(x, y, t) < 0, 1 outside, with a tanh interface."""
    coords = grid(n, ny)
    time = xr.DataArray(np.asarray(times, float), dims="time", attrs={"units": "time unit"})
    distance = (sdf(coords["x"], coords["y"], time) + 0 * time).transpose(..., "time", "x", "y")
    f = 0.5 * (1.0 + np.tanh(distance / 0.25))
    return f.assign_coords(time=time, **coords).assign_attrs(units="1", long_name="fibronectin")


def box(x0, x1, y0, y1):
    """Signed-distance-like function of an axis-aligned rectangle (negative inside)."""
    return lambda x, y, t: np.maximum(np.maximum(x0 - x, x - x1), np.maximum(y0 - y, y - y1))


def union(a, b):
    return lambda x, y, t: np.minimum(a(x, y, t), b(x, y, t))


def annulus(r_in, r_out, centre=(25.0, 0.0)):
    return lambda x, y, t: np.abs(np.hypot(x - centre[0], y - centre[1]) - 0.5 * (r_in + r_out)) - 0.5 * (r_out - r_in)


def diagonal_strip(length, width, start=(10.0, -10.0)):
    """A strip of ``length`` x ``width`` from ``start`` along the 45-degree direction."""

    def sdf(x, y, t):
        u = ((x - start[0]) + (y - start[1])) / np.sqrt(2)
        v = ((x - start[0]) - (y - start[1])) / np.sqrt(2)
        return np.maximum(np.maximum(-u, u - length), np.abs(v) - width / 2)

    return sdf


def one(da: xr.DataArray) -> float:
    return float(da.squeeze())


# --- vessel geometry -------------------------------------------------------------------


def test_straight_strip():
    f = field(box(10.0, 40.0, -1.0, 1.0))  # 30 long, 2 wide
    assert one(m.vessel_area(f)) == pytest.approx(60.0, rel=1e-12)  # pixel edges lie on the box edges
    assert one(m.vessel_length(f)) == pytest.approx(30.0, abs=2 * H)
    assert one(m.branch_points(f)) == 0
    assert one(m.vessel_segments(f)) == 1


@pytest.mark.parametrize("width", [1.0, 2.0, 4.0])
def test_strip_length_does_not_depend_on_width(width):
    f = field(box(10.0, 40.0, -width / 2, width / 2))
    assert one(m.vessel_length(f)) == pytest.approx(30.0, abs=H)  # measured: +0.10, -0.04, -0.04


def test_anisotropic_grid_uses_both_spacings():
    f = field(union(box(24.0, 26.0, -15.0, 15.0), box(5.0, 15.0, 20.0, 22.0)), ny=100)  # dx = 0.25, dy = 0.5
    assert one(m.vessel_area(f)) == pytest.approx(60.0 + 20.0, rel=1e-12)
    assert one(m.vessel_length(f)) == pytest.approx(30.0 + 10.0, abs=4 * 0.5)
    assert one(m.vessel_segments(f)) == 2


def test_round_blob_reads_its_diameter():
    f = field(lambda x, y, t: np.hypot(x - 25.0 - H / 2, y - H / 2) - 2.0)  # centred on a pixel: 1-pixel skeleton
    assert one(m.vessel_skeleton(f).sum(["x", "y"])) == 1
    assert one(m.vessel_length(f)) == pytest.approx(4.0, abs=2 * H)  # measured: 3.75


def test_diagonal_strip_counts_diagonal_steps_as_sqrt2():
    f = field(diagonal_strip(30.0, 2.0))
    assert one(m.vessel_length(f)) == pytest.approx(30.0, abs=2 * H)
    assert one(m.branch_points(f)) == 0


def test_t_junction():
    bar, stem = box(5.0, 45.0, -1.0, 1.0), box(24.0, 26.0, 0.0, 20.0)  # arms 40 and 20 (from the bar's axis)
    f = field(union(bar, stem))
    assert one(m.vessel_length(f)) == pytest.approx(60.0, abs=H)  # measured: +0.08
    assert one(m.branch_points(f)) == 1
    assert one(m.vessel_segments(f)) == 1


def test_annulus():
    r_in, r_out = 12.0, 15.0
    f = field(annulus(r_in, r_out))
    assert one(m.vessel_area(f)) == pytest.approx(np.pi * (r_out**2 - r_in**2), rel=0.02)
    # the sqrt(2) chain code over-reads directions between the axes and diagonals: a circle by ~5 %
    ratio = one(m.vessel_length(f)) / (2 * np.pi * 0.5 * (r_in + r_out))
    assert 1.0 < ratio < 1.07
    assert one(m.branch_points(f)) == 0
    assert one(m.vessel_segments(f)) == 1


def test_two_strips_are_two_segments():
    f = field(union(box(10.0, 40.0, -6.0, -4.0), box(10.0, 40.0, 4.0, 6.0)))
    ds = m.vessel_metrics(f)
    assert one(ds.vessel_segments) == 2
    assert one(ds.branch_points) == 0
    assert one(ds.vessel_length) == pytest.approx(60.0, abs=4 * H)
    assert one(m.vessel_area(f)) == pytest.approx(120.0, rel=1e-12)


def test_one_pixel_diagonal_line_is_one_segment():
    f = field(box(10.0, 40.0, -1.0, 1.0)) * 0 + 1
    i = np.arange(80, 120)
    f.values[0, i, i] = 0.0  # 40 pixels touching only at corners
    assert one(m.vessel_segments(f)) == 1
    assert one(m.branch_points(f)) == 0
    assert one(m.vessel_length(f)) == pytest.approx(39 * np.sqrt(2) * H, abs=2 * H)


def test_area_growth_of_a_lengthening_strip():
    f = field(lambda x, y, t: box(10.0, 20.0 + 5.0 * t, -1.0, 1.0)(x, y, t), times=[0.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(m.vessel_area(f).values, 2.0 * (10.0 + 5.0 * np.arange(4)))
    growth = m.vessel_area_growth(f)
    np.testing.assert_allclose(growth.values, 10.0)
    assert growth.attrs["units"] == "length unit^2/time unit"


def test_no_vessel_and_incomplete_frames():
    f = field(box(10.0, 40.0, -1.0, 1.0), times=[0.0, 1.0, 2.0])
    f[0] = 1.0
    f[2] = np.nan  # a padded frame of a combined sweep
    ds = xr.merge([m.vessel_area(f), m.vessel_metrics(f)])
    for name in ds.data_vars:
        assert ds[name].values[0] == 0, name
        assert np.isfinite(ds[name].values[1]), name
        assert np.isnan(ds[name].values[2]), name


def test_threshold_is_strict():
    # f = 0 for x < 10, 0.5 for 10 < x < 20, 1 beyond: f = threshold is matrix, not vessel
    x, y = grid()["x"], grid()["y"]
    f = (xr.where(x < 10, 0.0, xr.where(x < 20, 0.5, 1.0)) + 0 * y).assign_coords(grid())
    assert float(m.vessel_area(f, 0.5)) == pytest.approx(10.0 * 50.0, rel=1e-12)
    assert float(m.vessel_area(f, 0.6)) == pytest.approx(20.0 * 50.0, rel=1e-12)


def test_spacing_needs_coordinates():
    f = field(box(10.0, 40.0, -1.0, 1.0)).drop_vars("x")
    with pytest.raises(ValueError, match="coordinate"):
        m.vessel_area(f)


def test_metadata():
    f = field(box(10.0, 40.0, -1.0, 1.0))
    for da, units in [
        (m.vessel_mask(f), "1"),
        (m.vessel_area(f), "length unit^2"),
        (m.vessel_length(f), "length unit"),
        (m.branch_points(f), "1"),
        (m.vessel_segments(f), "1"),
        (m.vessel_skeleton(f), "1"),
    ]:
        assert da.attrs["units"] == units and da.attrs["long_name"], da.name
    assert m.vessel_skeleton(f).dims == f.dims


# --- trajectories ----------------------------------------------------------------------

T = np.arange(0.0, 10.01, 0.5)
V = 1.5


def cells(xy: np.ndarray, name: str = "position", units: str = "length unit") -> xr.DataArray:
    """xy of shape (cell_time, cell, 2) as position(cell_time, cell, axis) of dataset.py."""
    return xr.DataArray(
        xy,
        dims=("cell_time", "cell", "axis"),
        name=name,
        attrs={"units": units},
        coords={
            "cell_time": ("cell_time", T[: xy.shape[0]], {"units": "time unit"}),
            "cell": np.arange(xy.shape[1]),
            "axis": ["x", "y"],
        },
    )


def spreading() -> tuple[xr.DataArray, xr.DataArray]:
    """Cells 0 and 1 move apart along x at speed V from 2 apart; cell 2 rests between them."""
    s = 1.0 + V * T
    xy = np.stack([np.stack([25.0 - s, 25.0 + s, 25.0 + 0 * T], -1), np.full((T.size, 3), 3.0)], -1)
    v = np.zeros_like(xy)
    v[:, 0, 0], v[:, 1, 0] = -V, V
    return cells(xy), cells(v, "velocity", "length unit/time unit")


def test_spreading_cells():
    position, velocity = spreading()
    s = 1.0 + V * T
    np.testing.assert_allclose(m.mean_pairwise_distance(position), (2 * s + s + s) / 3)
    np.testing.assert_allclose(m.radius_of_gyration(position), np.sqrt(2 * s**2 / 3))
    np.testing.assert_allclose(m.mean_speed(velocity), 2 * V / 3)
    np.testing.assert_allclose(m.path_speed(position), 2 * V / 3)
    np.testing.assert_allclose(m.leading_x(position), 25.0 + s)
    np.testing.assert_allclose(m.mean_x(position), 25.0)
    assert m.leading_x(position).dims == ("cell_time",)


def test_missing_cells_are_skipped():
    position, velocity = spreading()
    padded = xr.concat([position, np.nan * position.isel(cell=[0]).assign_coords(cell=[3])], dim="cell")
    for metric in (
        m.mean_pairwise_distance,
        m.radius_of_gyration,
        m.path_speed,
        m.leading_x,
        m.mean_x,
        m.mean_distance_to,
    ):
        xr.testing.assert_allclose(metric(padded), metric(position))


def test_cell_heading_for_the_tumour():
    start = np.array([20.0, -40.0])  # 50 from (50, 0)
    heading = (np.array([50.0, 0.0]) - start) / 50.0
    xy = (start + 2.0 * T[:, None] * heading)[:, None, :]
    distance = m.mean_distance_to(cells(xy))
    np.testing.assert_allclose(distance, 50.0 - 2.0 * T)
    assert distance.attrs["units"] == "length unit"
    np.testing.assert_allclose(m.mean_distance_to(cells(xy), point=(20.0, -40.0)), 2.0 * T)


def test_paired_difference():
    position, _ = spreading()
    same = m.paired_difference(position, position.copy())
    assert float(abs(same.position_difference).max()) == 0 and float(abs(same.x_difference).max()) == 0
    shifted = position + xr.DataArray([3.0, 4.0], dims="axis", coords={"axis": ["x", "y"]})
    diff = m.paired_difference(position, shifted)
    np.testing.assert_allclose(diff.position_difference, 5.0)
    np.testing.assert_allclose(diff.x_difference, -3.0)  # a minus b
    assert diff.x_difference.dims == ("cell_time", "cell")


# --- sweeps ----------------------------------------------------------------------------

MU, M_, SEED = [1.0, 10.0, 100.0], [0.0, 1.0], [0, 1]
SWEEP_N = 100  # spacing 0.5
TIMES = [0.0, 1.0, 2.0]


def sweep() -> xr.Dataset:
    """mu x M x seed runs: strip length 10 + 5 i_mu + 2 t, width 2 + 2 M, y offset 5 seed;
    two cells at x = 10 + i_mu + 0.5 M + seed + t (+ 2 for cell 1), y = 0."""
    i_mu = xr.DataArray(np.arange(3.0), dims="mu", coords={"mu": MU})
    M = xr.DataArray(M_, dims="M", coords={"M": M_})
    seed = xr.DataArray(SEED, dims="seed", coords={"seed": SEED})
    time = xr.DataArray(TIMES, dims="time", coords={"time": TIMES})

    def sdf(x, y, t):
        return box(10.0, 20.0 + 5 * i_mu + 2 * t, 5 * seed - 1 - M, 5 * seed + 1 + M)(x, y, t)

    f = field(sdf, n=SWEEP_N, times=TIMES).transpose("mu", "M", "seed", ...)
    t = xr.DataArray(T, dims="cell_time", coords={"cell_time": T})
    x = 10 + i_mu + 0.5 * M + seed + t + xr.DataArray([0.0, 2.0], dims="cell", coords={"cell": [0, 1]})
    position = xr.concat([x, 0 * x], dim=xr.DataArray(["x", "y"], dims="axis", name="axis"))
    position = position.transpose("mu", "M", "seed", "cell_time", "cell", "axis")
    velocity = xr.ones_like(position) * xr.DataArray([1.0, 0.0], dims="axis", coords={"axis": ["x", "y"]})
    return xr.Dataset({"f": f, "position": position, "velocity": velocity}).assign_coords(time=time)


def expected_area() -> np.ndarray:
    length = 10.0 + 5 * np.arange(3)[:, None, None, None] + 2 * np.array(TIMES)
    width = 2.0 + 2 * np.array(M_)[None, :, None, None]
    return np.broadcast_to(length * width, (3, 2, 2, 3))


def test_sweep_keeps_its_leading_dims():
    ds = m.compute_metrics(sweep())
    lead = ("mu", "M", "seed")
    for name in ("vessel_area", "vessel_length", "branch_points", "vessel_segments", "vessel_area_growth"):
        assert ds[name].dims == (*lead, "time"), name
    for name in (
        "leading_x",
        "mean_x",
        "mean_speed",
        "path_speed",
        "mean_pairwise_distance",
        "radius_of_gyration",
        "mean_distance_to_point",
    ):
        assert ds[name].dims == (*lead, "cell_time"), name
    assert ds.attrs == {"threshold": 0.5}
    for name, var in ds.data_vars.items():
        assert var.attrs["long_name"] and var.attrs["units"].startswith(("1", "length unit")), name
    np.testing.assert_allclose(ds.vessel_area, expected_area())
    length = 10.0 + 5 * np.arange(3)[:, None, None, None] + 2 * np.array(TIMES)
    assert float(abs(ds.vessel_length - length).max()) <= 2 * 50.0 / SWEEP_N
    np.testing.assert_allclose(
        ds.vessel_area_growth, np.broadcast_to(2 * (2.0 + 2 * np.array(M_))[None, :, None, None], (3, 2, 2, 3))
    )
    assert (ds.vessel_segments == 1).all() and (ds.branch_points == 0).all()
    expected_x = (
        11 + np.arange(3)[:, None, None, None] + 0.5 * np.array(M_)[:, None, None] + np.array(SEED)[:, None] + T
    )
    np.testing.assert_allclose(ds.mean_x, expected_x)
    np.testing.assert_allclose(ds.mean_pairwise_distance, 2.0)
    np.testing.assert_allclose(ds.path_speed, 1.0)
    np.testing.assert_allclose(ds.mean_speed, 1.0)


def test_sweep_pair_and_dask_agree_with_eager():
    data = sweep()
    eager = m.compute_metrics(data, pair=("M", 0.0, 1.0))
    assert eager.x_difference.dims == ("mu", "seed", "cell_time", "cell")
    np.testing.assert_allclose(eager.x_difference, -0.5)  # ODE (M = 0) minus PDE (M = 1)
    lazy = m.compute_metrics(data.chunk({"mu": 1, "seed": 1}), pair=("M", 0.0, 1.0))
    assert lazy.vessel_length.chunks is not None
    xr.testing.assert_allclose(lazy.compute(), eager)


def test_cached_metrics(tmp_path):
    data = sweep()
    for i in range(2):
        write_run(data.isel(mu=i, M=0, seed=0, drop=True), tmp_path / f"run{i}.nc")
    first = m.cached_metrics(tmp_path)
    cache = tmp_path / "analysis" / m.CACHE_NAME  # beside the runs, not among them
    np.testing.assert_allclose(first.vessel_area.transpose("run", "time"), expected_area()[:2, 0, 0])
    assert list(first.run.values) == ["run0", "run1"]
    written = cache.stat().st_mtime_ns
    xr.testing.assert_identical(m.cached_metrics(tmp_path), first)
    assert cache.stat().st_mtime_ns == written  # reused, not rewritten

    write_run(data.isel(mu=2, M=0, seed=0, drop=True), tmp_path / "run0.nc")
    later = cache.stat().st_mtime_ns + 10**9
    os.utime(tmp_path / "run0.nc", ns=(later, later))
    again = m.cached_metrics(tmp_path)
    np.testing.assert_allclose(again.vessel_area.sel(run="run0"), expected_area()[2, 0, 0])
    assert not list(tmp_path.glob(".*tmp*"))
