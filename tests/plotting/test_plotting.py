"""plotting: every figure kind renders from a small real sweep, with its panels, labels and colour bars;
``angio-sweep plot`` on a folder with a failed and a missing run marks them and exits 0."""

from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from conftest import experiment_text

from angio_sweep.analysis import metrics
from angio_sweep.api import resolve_scene
from angio_sweep.cli.plot import plot_main
from angio_sweep.plotting import (
    animate_run,
    cell_kernel_field,
    facet_snapshots,
    field_snapshots,
    fields_with_trajectories,
    h_snapshots,
    load_collection,
    metric_over_time,
    metric_vs_parameter,
    paired_difference,
    plot_folder,
    sweep_metrics,
    vegf_figure,
    x_trajectories,
)
from angio_sweep.plotting.cells import paired_values
from angio_sweep.plotting.metric_plots import metric_vs_parameter_values
from angio_sweep.simulation import simulate
from angio_sweep.sweep import atomic, runfile
from angio_sweep.sweep import folder as sweep_folder
from angio_sweep.sweep.plan import run_id

MU, M, SEEDS = (1.0, 100.0), (0.0, 1.0), (0, 1)
FAILED = {"mu": 100.0, "M": 1.0, "seed": 0}
REASON = "f left [-0.5, 1.5] at step 120"
PNG = b"\x89PNG\r\n\x1a\n"


def tiny(scene: str = "tumour", **overrides):
    """A run of a few hundredths of a second: 24 x 24 grid, t_end 0.4, fields every 0.1."""
    base = {"grid": {"shape": [24, 24]}, "time": {"t_end": 0.4}, "output": {"field_interval": 0.1}}
    return resolve_scene(scene, **{**base, **overrides})


def as_failed(ds: xr.Dataset) -> xr.Dataset:
    """A real run turned into a failed one: its first two snapshots kept, status and reason set."""
    out = ds.isel(time=slice(0, 2), cell_time=slice(0, 2))
    out.attrs.update(status="failed", failure_reason=REASON, failure_step=120, failure_time=0.24)
    return out


SWEEP = experiment_text(
    "tiny-sweep",
    shape=24,
    t_end=0.4,
    field_interval=0.1,
    cell_interval=None,
    replicates=2,
    axes=(("{mu}", "params.mu", [1.0, 100.0]), ("{m}", "params.M", [0.0, 1.0])),
)


def write_sweep(folder, mu: str = "mu", m: str = "M", failed: dict | None = FAILED):
    """mu x M x seed = 2 x 2 x 2 runs of the tumour scene with their manifest; the ``failed`` point failed.

    The axes may take any names: figures find them by their keys (params.mu, params.M).
    """
    from angio_sweep.sweep.experiment import load_experiment

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sweep.toml").write_text(SWEEP.format(mu=mu, m=m))
    experiment = load_experiment(folder / "sweep.toml")
    for run in experiment.sweep.runs:
        ds = simulate.run(run.config)
        point = {"mu": run.config.params.mu, "M": run.config.params.M, "seed": run.config.seed}
        if point == failed:
            ds = as_failed(ds)
        runfile.write_run(ds, runfile.run_path(folder, run.run_id))
    atomic.write_json_atomic(folder / sweep_folder.MANIFEST, sweep_folder.build_manifest(experiment))
    return folder


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    """mu x M x seed = 2 x 2 x 2 runs of the tumour scene in one folder; mu = 100, M = 1, seed 0 failed."""
    return write_sweep(tmp_path_factory.mktemp("sweep") / "tiny-sweep")


@pytest.fixture(scope="module")
def collection(sweep_dir):
    return load_collection(sweep_dir)


@pytest.fixture(scope="module")
def run_h():
    """One completed run that saved H (the chemotaxis scene: cells drift to +x)."""
    return simulate.run(tiny("chemotaxis", output={"field_interval": 0.1, "fields": ["f", "H"]}))


def data_axes(fig) -> list:
    """Panels that show data: images, lines or collections; colour-bar axes excluded."""
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>" and (ax.images or ax.lines or ax.collections)]


def colorbars(fig) -> list:
    return [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]


def labelled(ax, which: str) -> bool:
    """An axis is labelled if it, or a panel sharing it (label_outer drops inner labels), has a label."""
    shared = ax.get_shared_x_axes() if which == "x" else ax.get_shared_y_axes()
    return any((a.get_xlabel() if which == "x" else a.get_ylabel()) for a in shared.get_siblings(ax))


def check_figure(fig, tmp_path, panels: int, colorbar: bool) -> None:
    """Renders to a non-empty PNG, with ``panels`` data panels, each axis labelled, a colour bar if a field."""
    path = tmp_path / "figure.png"
    fig.savefig(path, dpi=60)
    assert path.read_bytes()[:8] == PNG and path.stat().st_size > 2000
    axes = data_axes(fig)
    assert len(axes) == panels
    for ax in axes:
        assert labelled(ax, "x") and labelled(ax, "y"), ax.get_title()
    assert bool(colorbars(fig)) == colorbar
    assert fig.get_suptitle()


def all_text(fig) -> str:
    return "\n".join(t.get_text() for ax in fig.axes for t in [*ax.texts, ax.title])


# --- the figure functions ------------------------------------------------------------------


def test_field_snapshots_one_panel_per_time_with_cells(run_h, tmp_path):
    fig = field_snapshots(run_h, times=[0.0, 0.2, 0.4])
    check_figure(fig, tmp_path, panels=3, colorbar=True)
    for ax, t in zip(data_axes(fig), (0.0, 0.2, 0.4)):
        assert ax.images[0].get_clim() == (0.0, 1.0)
        assert len(ax.collections[0].get_offsets()) == run_h.sizes["cell"]
        assert ax.get_title() == f"t = {t:g}"
    assert "chemotaxis" in fig.get_suptitle() and "mu = 10" in fig.get_suptitle()


def test_field_snapshots_default_times_spread_over_the_run(run_h, tmp_path):
    fig = field_snapshots(run_h)
    # evenly spaced: five snapshots 0, 0.1, ..., 0.4 are all shown, not 0, 0.1, 0.3, 0.4 (0.2 skipped)
    assert [ax.get_title() for ax in data_axes(fig)] == ["t = 0", "t = 0.1", "t = 0.2", "t = 0.3", "t = 0.4"]


@pytest.mark.parametrize(
    "saved, shown",
    [
        (np.arange(31.0), [0, 10, 20, 30]),
        (np.arange(0, 2.01, 0.5), [0, 0.5, 1, 1.5, 2]),
        (np.arange(9.0), [0, 2, 4, 6, 8]),
        (np.arange(8.0), [0, 7 / 3, 14 / 3, 7]),  # 7 intervals: nearest to even
    ],
)
def test_default_times_are_evenly_spaced_snapshots(saved, shown):
    from angio_sweep.plotting._common import default_times

    times = default_times(xr.Dataset(coords={"time": saved}))
    if len(saved) == 8:  # no stride divides 7 intervals into 1-4 panels but 1: the nearest snapshots
        assert times == [0.0, 2.0, 5.0, 7.0]
    else:
        assert times == pytest.approx(shown)


def test_titles_wrap_between_phrases_never_within_one():
    from angio_sweep.plotting._common import fit_lines, wrap

    text = "f and cells over time - tumour: mu = 100, M = 1, seed = 0, noise = 0.5 (256 x 256 grid)"
    for lines in (wrap(text, 30).splitlines(), fit_lines(text, 2.5, 9).splitlines()):
        assert len(lines) > 1 and " ".join(lines) == text
        assert not any(line.endswith(("=", "mu", "(256", "x")) for line in lines), lines


def test_h_recomputed_from_positions_equals_the_saved_h(run_h):
    h_tol = float(run_h.attrs["stepper_h_tol"])  # the solver's H omits at most h_tol of the full sum
    for t in run_h["time"].values:
        np.testing.assert_allclose(cell_kernel_field(run_h, t), run_h["H"].sel(time=t), rtol=0, atol=h_tol)


@pytest.mark.parametrize("saved", [True, False])
def test_h_snapshots_saved_or_recomputed(run_h, tmp_path, saved):
    ds = run_h if saved else run_h.drop_vars("H")
    fig = h_snapshots(ds, times=[0.1, 0.3])
    check_figure(fig, tmp_path, panels=2, colorbar=True)
    assert ("saved" if saved else "recomputed") in fig.get_suptitle()


def test_x_trajectories_one_line_per_cell_up_to_t_max(run_h, tmp_path):
    fig = x_trajectories(run_h, t_max=0.3)
    check_figure(fig, tmp_path, panels=1, colorbar=False)
    lines = data_axes(fig)[0].lines
    assert len(lines) == run_h.sizes["cell"]
    assert max(line.get_xdata().max() for line in lines) == pytest.approx(0.3)


def test_paired_difference_is_ode_minus_pde_per_cell(collection, tmp_path):
    ode, pde = (collection.run(collection.run_at({"mu": 1.0, "M": m, "seed": 1})) for m in M)
    fig = paired_difference(ode, pde)
    check_figure(fig, tmp_path, panels=2, colorbar=False)
    assert all(len(ax.lines) >= ode.sizes["cell"] for ax in data_axes(fig))
    expected = metrics.paired_difference(ode["position"], pde["position"])
    xr.testing.assert_allclose(paired_values(ode, pde)["x_difference"], expected["x_difference"])
    assert "ODE (M = 0) minus PDE (M = 1)" in fig.get_suptitle()


def test_paired_difference_refuses_different_seeds(collection):
    a = collection.run(collection.run_at({"mu": 1.0, "M": 0.0, "seed": 0}))
    b = collection.run(collection.run_at({"mu": 1.0, "M": 1.0, "seed": 1}))
    with pytest.raises(ValueError, match="same seed"):
        paired_difference(a, b)


def test_vegf_figure_with_contours(run_h, tmp_path):
    fig = vegf_figure(run_h)
    check_figure(fig, tmp_path, panels=1, colorbar=True)
    assert data_axes(fig)[0].collections  # the contour lines
    assert "c (VEGF)" in colorbars(fig)[0].get_ylabel()


def test_fields_with_trajectories_two_rows_one_column_per_run(collection, tmp_path):
    runs = [collection.run(collection.run_at({"mu": mu, "M": 1.0, "seed": 1})) for mu in MU]
    fig = fields_with_trajectories(runs, time=30.0, t_max=20.0)
    check_figure(fig, tmp_path, panels=4, colorbar=True)
    titles = [ax.get_title() for ax in data_axes(fig)]
    assert "mu = 1: f at t = 0.4" in titles and "mu = 100: x of every cell to t = 0.4" in titles
    # the runs end at t = 0.4: the title gives the times shown, and says that t = 30 was not saved
    title = fig.get_suptitle().replace("\n", " ")
    assert "f at t = 0.4 and x(t) up to t = 0.4" in title and "t = 20" not in title
    assert "NOT SAVED" in title and "t = 30 (shown: t = 0.4)" in title


def test_fields_with_trajectories_default_time_is_each_runs_last(collection):
    runs = [collection.run(collection.run_at({"mu": mu, "M": 1.0, "seed": 1})) for mu in MU]
    fig = fields_with_trajectories(runs, time=None)
    assert "f at t = 0.4" in fig.get_suptitle() and "NOT SAVED" not in fig.get_suptitle()


def test_facets_mark_the_failed_run(collection, tmp_path):
    fig = facet_snapshots(collection.combined(), rows="mu", cols="M")
    check_figure(fig, tmp_path, panels=3, colorbar=True)  # 4 facets at seed 0, one of them failed
    assert len(colorbars(fig)) == 1
    assert "failed" in all_text(fig) and REASON in all_text(fig).replace("\n", " ")
    titles = {ax.get_title() for ax in fig.axes if ax.get_label() != "<colorbar>"}
    assert titles == {f"mu = {mu:g}, M = {m:g}" for mu in MU for m in M}
    assert "seed = 0" in fig.get_suptitle() and "t = 0.4" in fig.get_suptitle()


def test_facets_other_dims_and_selection(collection, tmp_path):
    fig = facet_snapshots(collection.combined(), rows="seed", cols="mu", select={"M": 1.0})
    check_figure(fig, tmp_path, panels=3, colorbar=True)
    assert "M = 1" in fig.get_suptitle()
    with pytest.raises(ValueError, match="not a sweep dimension"):
        facet_snapshots(collection.combined(), rows="alpha")


def test_metric_vs_parameter_mean_and_spread_over_seeds(collection, tmp_path):
    values_ds = sweep_metrics(collection.combined())
    assert set(values_ds["vessel_area"].dims) == {"mu", "M", "seed", "time"}
    assert np.isnan(values_ds["vessel_area"].sel(FAILED)).all()  # the failed run is not measured
    fig = metric_vs_parameter(values_ds, "mean_x", x="mu", hue="M")
    check_figure(fig, tmp_path, panels=1, colorbar=False)
    assert [t.get_text() for t in data_axes(fig)[0].get_legend().get_texts()] == ["M = 0", "M = 1"]
    assert data_axes(fig)[0].get_xscale() == "log"
    values = metric_vs_parameter_values(values_ds, "mean_x", x="mu", hue="M")
    direct = metrics.mean_x(collection.run(collection.run_at({"mu": 1.0, "M": 0.0, "seed": 1}))["position"])
    assert float(values["value"].sel(mu=1.0, M=0.0, seed=1)) == pytest.approx(float(direct[-1]))
    assert int(values["n"].sel(mu=100.0, M=1.0)) == 1  # one seed left where the other failed
    with pytest.raises(ValueError, match="unknown metric"):
        metric_vs_parameter(values_ds, "vessel_volume", x="mu")


def test_metric_over_time_coloured_by_a_dim(collection, tmp_path):
    fig = metric_over_time(sweep_metrics(collection.combined()), "vessel_area", hue="mu")
    check_figure(fig, tmp_path, panels=1, colorbar=False)
    ax = data_axes(fig)[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["mu = 1", "mu = 100"]
    assert not np.array_equal(ax.lines[0].get_color(), ax.lines[1].get_color())


def test_animation_is_an_mp4_with_a_frame_per_cell_snapshot(run_h, tmp_path):
    import imageio_ffmpeg

    from angio_sweep.plotting.animation import frame_times, movie_fps

    path = animate_run(run_h, tmp_path / "movie", dpi=40)
    assert path.suffix == ".mp4" and path.stat().st_size > 0  # imageio-ffmpeg ships the ffmpeg binary
    frames = frame_times(run_h)
    assert len(frames) == max(run_h.sizes["cell_time"], run_h.sizes["time"])
    n_frames, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert n_frames == len(frames)
    # a movie lasts 4 to 20 s whatever the snapshots: 5 frames are not a 1 s flash, 3000 not 8 minutes
    for n in (5, 12, 120, 3000):
        assert 4.0 <= n / movie_fps(n) <= 20.0 or movie_fps(n) in (1, 24), n


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_animation_draws_each_frame_once(run_h, tmp_path, monkeypatch, suffix):
    """One draw a frame, plus the one that lays the figure out (matplotlib's own save loop drew each frame three
    times: once after the frame, once to lay out again, once to render)."""
    from matplotlib.figure import Figure

    from angio_sweep.plotting import animation
    from angio_sweep.plotting.animation import frame_times

    draws = []
    draw = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda fig, renderer: draws.append(1) or draw(fig, renderer))
    monkeypatch.setattr(animation, "animation_suffix", lambda: suffix)
    path = animate_run(run_h, tmp_path / "movie", dpi=40)
    assert path.suffix == suffix and path.stat().st_size > 0
    assert len(draws) == len(frame_times(run_h)) + 1


def test_no_pyplot_figures_are_left_behind(run_h):
    field_snapshots(run_h)
    if "matplotlib.pyplot" in sys.modules:
        assert sys.modules["matplotlib.pyplot"].get_fignums() == []


# --- folders and the command --------------------------------------------------------------


def test_plot_main_marks_failed_and_missing_runs(sweep_dir, tmp_path, capsys):
    folder = tmp_path / "runs"
    shutil.copytree(sweep_dir, folder)
    missing = load_collection(sweep_dir).run_at({"mu": 1.0, "M": 0.0, "seed": 0})
    (folder / f"{missing}.nc").unlink()
    assert plot_main([str(folder), "--kind", "facets", "metric", "snapshots", "--metric", "vessel_area"]) == 0
    figures = folder / "figures"
    written = capsys.readouterr().out.split()
    assert written and all((figures / p.split("/")[-1]).stat().st_size > 0 for p in written)
    panels = {
        (row.mu, row.M): (row.status, row.failure_reason)
        for row in pd.read_csv(figures / "facets_mu-x-M_seed0.csv").itertuples()
    }
    assert panels[(100.0, 1.0)] == ("failed", REASON) and panels[(1.0, 0.0)][0] == "missing"
    assert (figures / "metric_vessel_area_vs_mu.csv").is_file()


def test_plot_folder_default_kinds(sweep_dir, tmp_path):
    written = plot_folder(
        sweep_dir,
        out=tmp_path,
        kinds=["snapshots", "trajectories", "paired", "mu-comparison", "metric-time"],
        metrics=["mean_x"],
    )
    names = {p.name for p in written}
    assert "snapshots_mu1_M0_seed0.png" in names and "trajectories_mu1_M0_seed0.csv" in names
    assert "paired_M0-1_mu1_seed0.png" in names and "mu-comparison_M0_seed0.png" in names
    assert {"metric-time_mean_x_by_mu_M0.png", "metric-time_mean_x_by_mu_M1.png"} <= names  # one per M


def test_plot_main_on_a_lone_failed_run(tmp_path, capsys):
    runfile.write_run(as_failed(simulate.run(tiny())), tmp_path / "failed.nc")
    assert plot_main([str(tmp_path), "--kind", "snapshots", "facets", "metric"]) == 0
    captured = capsys.readouterr()
    assert (tmp_path / "figures" / "snapshots_tumour.png").is_file()
    assert "skipped facets" in captured.err and "skipped metric" in captured.err


def test_figures_follow_axis_keys_not_dim_names(tmp_path):
    """Axes named 'rate' (params.mu) and 'model' (params.M) still give Figs 8 and 11-13 and the facets."""
    folder = write_sweep(tmp_path / "renamed", mu="rate", m="model", failed=None)
    written = {p.name for p in plot_folder(folder, kinds=["paired", "mu-comparison", "facets"])}
    assert "paired_model0-1_rate1_seed0.png" in written
    assert "mu-comparison_model0_seed0.png" in written
    assert "facets_rate-x-model_seed0.png" in written


def test_a_folder_without_a_manifest_lists_its_runs_and_guesses_no_dims(tmp_path):
    for m in M:
        config = tiny("sprouting", params={"M": m})
        runfile.write_run(simulate.run(config), runfile.run_path(tmp_path, run_id(config)))
    collection = load_collection(tmp_path)
    assert collection.dims == ["run"] and collection.key_dim("params.M") is None
    assert plot_folder(tmp_path, kinds=["paired"], out=tmp_path / "figs") == []  # no M axis: not drawn


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--rows", "alpha"], "not a sweep dimension"),
        (["--run", "0123456789abcdef"], "no run"),
        (["--metric", "vessel_volume"], "unknown metric"),
    ],
)
def test_plot_main_invalid_input_exits_2_and_draws_nothing(sweep_dir, tmp_path, capsys, argv, message):
    assert plot_main([str(sweep_dir), "--out", str(tmp_path / "figs"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "figs").exists()


def test_plot_main_missing_folder(tmp_path, capsys):
    assert plot_main([str(tmp_path / "nowhere")]) == 2
    assert "no such folder" in capsys.readouterr().err


def test_folder_with_a_sweep_manifest(tmp_path):
    from angio_sweep.api import open_sweep
    from angio_sweep.sweep.experiment import load_experiment

    text = """
[experiment]
name = "tiny"
scene = "tumour"
[grid]
shape = [24, 24]
[time]
t_end = 0.2
[output]
field_interval = 0.1
[sweep]
replicates = 2
[[sweep.axes]]
name = "mu"
key = "params.mu"
values = [1.0, 100.0]
"""
    (tmp_path / "tiny.toml").write_text(text)
    experiment = load_experiment(tmp_path / "tiny.toml")
    folder = tmp_path / "results"
    for run in experiment.sweep.runs:
        runfile.write_run(simulate.run(run.config), folder / f"{run.run_id}.nc")
    atomic.write_json_atomic(folder / sweep_folder.MANIFEST, sweep_folder.build_manifest(experiment))
    collection = load_collection(folder)
    assert collection.dims == ["mu", "seed"]
    fig = facet_snapshots(collection.combined())
    assert len(data_axes(fig)) == 4 and "tiny" in fig.get_suptitle()
    assert len(data_axes(facet_snapshots(open_sweep(folder)))) == 4  # the lazy combined dataset draws alike
    written = plot_folder(folder, kinds=["facets", "metric", "snapshots"], metrics=["vessel_area"])
    assert {p.name for p in written} >= {
        "facets_mu-x-seed.png",
        "metric_vessel_area_vs_mu.png",
        "snapshots_mu1_seed0.png",
    }


def test_plot_main_on_a_1d_run_draws_trajectories_and_skips_fields(tmp_path, capsys):
    one_d = {
        "grid": {"domain": [[0.0, 50.0]], "shape": [32]},
        "vegf": {"kind": "linear", "slope": [100.0]},
        "cells": {
            "count": 4,
            "position_mean": [0.05],
            "position_std": [1.0],
            "polarity_mean": [1.0],
            "polarity_std": [0.0],
        },
    }
    runfile.write_run(simulate.run(tiny("sprouting", **one_d)), tmp_path / "one.nc")
    assert plot_main([str(tmp_path), "--kind", "snapshots", "trajectories", "metric-time"]) == 0
    assert (tmp_path / "figures" / "trajectories_sprouting.png").is_file()
    err = capsys.readouterr().err
    assert "skipped snapshots of sprouting: fields are drawn for 2-D runs only" in err and "2-D only" in err


# --- issue 11: times from the data, failed runs, unsaved times, clipping, defaults -----------


def inside(fig) -> list[str]:
    """Texts (titles, suptitle, notes, labels) that run past the figure's edges once drawn: clipped."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    width, height = fig.bbox.width, fig.bbox.height
    texts = [fig._suptitle] if fig._suptitle is not None else []
    texts += list(fig.texts)
    for ax in fig.axes:
        texts += [ax.title, ax.xaxis.label, ax.yaxis.label, *ax.texts]
    out = []
    for text in texts:
        if not text.get_text() or not text.get_visible():
            continue
        box = text.get_window_extent(renderer)
        if box.x0 < -1 or box.x1 > width + 1 or box.y0 < -1 or box.y1 > height + 1:
            out.append(text.get_text())
    return out


def test_titles_are_never_clipped(run_h, collection):
    long = run_h.assign_attrs(
        name="a-rather-long-experiment-name-as-users-write-them-for-sweeps",
        status="failed",
        failure_time=0.3,
        failure_reason="f left [-0.5, 1.5] at step 150",
    )
    values_ds = sweep_metrics(collection.combined())
    figures = [
        x_trajectories(long),
        vegf_figure(long),
        field_snapshots(long, times=[0.1]),
        h_snapshots(long, times=[0.1]),
        metric_vs_parameter(values_ds, "mean_x", x="mu", hue="M"),
        metric_over_time(values_ds, "mean_x", hue="mu"),
    ]
    for fig in figures:
        assert inside(fig) == [], fig.get_suptitle()


def test_failed_run_is_marked_with_its_failure_time(collection, tmp_path):
    fig = facet_snapshots(collection.combined(), rows="mu", cols="M", failure_times=collection.failure_times())
    assert f"failed at t = 0.24: {REASON}" in all_text(fig).replace("\n", " ")


def test_a_folder_of_failed_runs_keeps_domain_axes_and_failure_times(tmp_path):
    folder = write_sweep(tmp_path / "all-failed", failed=None)
    for path in folder.glob("*.nc"):
        ds = runfile.read_run(path)
        runfile.write_run(as_failed(ds), path)
    written = plot_folder(folder, kinds=["facets"], out=tmp_path / "figs")
    assert written
    collection = load_collection(folder)
    sweep = collection.combined(time=0.1)
    fig = facet_snapshots(sweep, "mu", "M", select={"seed": 0}, failure_times=collection.failure_times())
    title = fig.get_suptitle().replace("\n", " ")
    assert "nan" not in title and "no run completed" in title
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert all("failed at t = 0.24" in " ".join(t.get_text() for t in ax.texts).replace("\n", " ") for ax in panels)
    corner = panels[-len(M)]  # bottom left: carries the labels
    assert "length" in corner.get_xlabel() and corner.get_xlim() == pytest.approx((0.0, 50.0))


def test_time_not_saved_warns_on_stderr_and_in_the_figure(sweep_dir, tmp_path, capsys):
    assert (
        plot_main([str(sweep_dir), "--out", str(tmp_path / "figs"), "--kind", "snapshots", "facets", "--time", "99"])
        == 0
    )
    err = capsys.readouterr().err
    assert "warning: --time" in err and "t = 99 (shown: t = 0.4)" in err
    collection = load_collection(sweep_dir)
    run = collection.run(collection.run_ids()[0])
    assert "NOT SAVED" in field_snapshots(run, times=[99.0]).get_suptitle()
    assert "NOT SAVED" not in field_snapshots(run, times=[0.4]).get_suptitle()
    with pytest.warns(UserWarning, match="t = 99"):
        plot_folder(sweep_dir, kinds=["facets"], out=tmp_path / "api", times=[99.0])


def test_trajectories_leave_a_margin_beyond_the_walls(run_h):
    ds = run_h.copy(deep=True)
    ds["position"].loc[{"axis": "x", "cell": ds["cell"].values[0]}] = 0.0  # one cell held at the left wall
    ax = data_axes(x_trajectories(ds))[0]
    lo, hi = ax.get_ylim()
    assert lo < -0.03 * 50.0 and hi > 50.0 * 1.03  # the wall cell's line is drawn inside the frame
    assert f"t = 0 to {float(ds['cell_time'].values[-1]):g}" in ax.get_title()


def test_x_trajectories_title_gives_the_time_plotted(run_h):
    ax = data_axes(x_trajectories(run_h))[0]  # default t_max 20; the run ends at 0.4
    assert "to 0.4" in ax.get_title() and "20" not in ax.get_title()


VEGF_AXIS = '[[sweep.axes]]\nname = "vegf"\nkey = "vegf"\nvalues = [{ kind = "none" }, { kind = "linear", slope = [100.0, 0.0] }]\nlabels = ["none", "linear"]\n'
VEGF_SWEEP = experiment_text(
    "tiny-vegf",
    shape=24,
    t_end=0.4,
    field_interval=0.1,
    cell_interval=None,
    axes=(("mu", "params.mu", [1.0, 100.0]),),
    extra=VEGF_AXIS,
)


@pytest.fixture(scope="module")
def vegf_dir(tmp_path_factory):
    from angio_sweep.sweep.experiment import load_experiment

    folder = tmp_path_factory.mktemp("vegf") / "tiny-vegf"
    folder.mkdir()
    (folder / "sweep.toml").write_text(VEGF_SWEEP)
    experiment = load_experiment(folder / "sweep.toml")
    for run in experiment.sweep.runs:
        runfile.write_run(simulate.run(run.config), runfile.run_path(folder, run.run_id))
    atomic.write_json_atomic(folder / sweep_folder.MANIFEST, sweep_folder.build_manifest(experiment))
    return folder


def test_small_sweep_default_draws_every_run_and_no_c0_panel(vegf_dir, tmp_path, capsys):
    assert (
        plot_main(
            [
                str(vegf_dir),
                "--out",
                str(tmp_path),
                "--kind",
                "snapshots",
                "vegf",
                "metric",
                "metric-time",
                "--metric",
                "vessel_area",
            ]
        )
        == 0
    )
    names = {p.name for p in tmp_path.iterdir()}
    err = capsys.readouterr().err
    assert {f"snapshots_mu{mu:g}_vegf{v}.png" for mu in MU for v in ("none", "linear")} <= names
    assert "vegf_mu1_vegflinear.png" in names and "vegf_mu100_vegflinear.png" not in names  # once per profile
    assert "the same VEGF as vegf_mu1_vegflinear" in err
    assert not any(n.startswith("vegf_") and "vegfnone" in n for n in names)
    assert "no VEGF in this run (c = 0 everywhere)" in err
    # metric plots cover every VEGF profile: a colour each against mu, a file each over time (coloured by mu)
    assert "metric_vessel_area_vs_mu.png" in names
    table = pd.read_csv(tmp_path / "metric_vessel_area_vs_mu.csv")
    assert set(table["vegf"]) == {"none", "linear"}
    assert {"metric-time_vessel_area_by_mu_vegfnone.png", "metric-time_vessel_area_by_mu_vegflinear.png"} <= names


def test_a_large_sweep_draws_the_first_run_and_says_so(sweep_dir, tmp_path, capsys):
    assert plot_main([str(sweep_dir), "--out", str(tmp_path), "--kind", "snapshots"]) == 0
    assert len(list(tmp_path.glob("snapshots_*.png"))) == 1
    assert "--run all for every run" in capsys.readouterr().err


def test_metric_plots_say_no_vessels_when_f_never_falls_below_the_threshold(collection):
    values_ds = sweep_metrics(collection.combined())
    assert float(values_ds["vessel_area"].max()) > 0.0  # mu = 100 degrades a few grid cells below 0.5
    flat = values_ds.assign({k: values_ds[k] * 0.0 for k in ("vessel_area", "vessel_length")})  # a scene without
    for fig in (
        metric_vs_parameter(flat, "vessel_length", x="mu", hue="M"),
        metric_over_time(flat, "vessel_area", hue="mu"),
    ):
        ax = data_axes(fig)[0]
        assert "no vessels (f never below 0.5)" in all_text(fig)
        assert ax.get_ylim()[1] - ax.get_ylim()[0] > 0.5  # not a ±0.04 axis around zero
    assert "no vessels" not in all_text(metric_over_time(values_ds, "vessel_area", hue="mu"))
    assert "no vessels" not in all_text(metric_vs_parameter(flat, "mean_x", x="mu"))  # not a vessel metric


def _wp_table(stock: bool = True, backend: str | None = None):
    """A work-precision table on one grid: a fast method and (optionally) a py-pde stock solver."""
    rows = [
        ("fast", "semi-implicit", 0.004, 2e-3, 1.0),
        ("fast", "semi-implicit", 0.002, 5e-4, 2.0),
        ("py-pde explicit Euler", "pypde", 0.004, 4e-3, 10.0),
        ("py-pde explicit Euler", "pypde", 0.002, 1e-4, 100.0),
    ]
    rows = rows if stock else rows[:2]
    method, stepper, dt, err, cost = (np.array(c, dtype=object if i < 2 else float) for i, c in enumerate(zip(*rows)))
    n = len(rows)
    extra = {}
    if backend is not None:  # as the table builder records each row's stepper
        steppers = [{"name": s} if s != "pypde" else {"name": s, "backend": backend} for s in stepper]
        extra["stepper_json"] = ("row", np.array([json.dumps(s) for s in steppers], object))
    return xr.Dataset(
        {
            "role": ("row", np.array(["method"] * n, object)),
            "method": ("row", method),
            "stepper": ("row", stepper),
            "grid": ("row", np.array(["64x64"] * n, object)),
            "dt": ("row", dt),
            "field_l2_grid": (("row", "time"), err[:, None]),
            "compute_time": (("row", "time"), cost[:, None]),
            **extra,
        },
        coords={"row": np.arange(n), "time": [1.0]},
    )


def test_work_precision_headline_names_the_stock_solvers_backend():
    """A comparison against py-pde on its numpy backend says so (numba would be faster)."""
    from angio_sweep.plotting.studies import headline_ratio, headline_text

    text = headline_text(headline_ratio(_wp_table(backend="numpy"), "field_l2", 1.0))
    assert "(py-pde explicit Euler, numpy backend)" in text
    assert "backend" not in headline_text(headline_ratio(_wp_table(), "field_l2", 1.0))  # a table without it


def test_work_precision_headline_is_the_ratio_at_a_stated_error_level():
    from angio_sweep.analysis.workprecision import time_at_error
    from angio_sweep.plotting.studies import headline_ratio, headline_text

    h = headline_ratio(_wp_table(), "field_l2", 1.0)
    fast = time_at_error([1.0, 2.0], [2e-3, 5e-4], 1e-3)[0]
    stock = time_at_error([10.0, 100.0], [4e-3, 1e-4], 1e-3)[0]
    assert h["level"] == 1e-3 and h["fastest"] == "fast" and h["stock"] == "py-pde explicit Euler"
    assert h["ratio"] == pytest.approx(stock / fast) and h["bound"] == ""
    assert fast == pytest.approx(np.sqrt(2.0))  # halfway in log error between (1, 2e-3) and (2, 5e-4)
    assert f"{stock / fast:.3g}x faster" in headline_text(h) and "0.001 on 64²" in headline_text(h)
    assert headline_ratio(_wp_table(), "field_l2", 1.0, level=1e-5) is None  # nobody reaches it
    assert headline_ratio(_wp_table(stock=False), "field_l2", 1.0) is None  # no py-pde solver to compare with
