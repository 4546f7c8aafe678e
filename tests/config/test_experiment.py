"""experiment: the shipped files validate to the paper's settings; loading is strict; running writes results."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import experiment_text

from angio_sweep.api import run_experiment as run_experiment_file
from angio_sweep.config.errors import ConfigError
from angio_sweep.config.schema import GaussianVegf, LinearVegf
from angio_sweep.config.steppers import PointwiseStepper, SemiImplicitStepper
from angio_sweep.simulation import simulate
from angio_sweep.sweep.experiment import load_experiment
from angio_sweep.sweep.plan import run_id
from angio_sweep.sweep.runfile import read_run

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
PAPER_FILES = ["collision", "chemotaxis", "sprouting", "sprouting-ode", "tumour"]
FIGURE_FILES = ["fig-1-4-basic", "fig-5-8-sprouting", "fig-9-13-tumour", "fig-10-tumour-long"]

TINY = experiment_text()
FAILING = TINY + "[params]\nmu = 100.0\n[checks]\nf_lower = 0.999\n"  # f drops below 0.999 in the first step


def write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# --- the shipped files ---------------------------------------------------------------


def test_the_paper_files_are_shipped():
    stems = {p.stem for p in EXPERIMENTS.glob("*.toml")}
    assert {*PAPER_FILES, *FIGURE_FILES, "quick", "paper-sweep"} <= stems


def _experiment_files() -> list[Path]:
    """The shipped experiment files (experiments/ also holds other kinds, e.g. [study] files)."""
    import tomllib

    return [p for p in sorted(EXPERIMENTS.glob("*.toml")) if "experiment" in tomllib.loads(p.read_text())]


@pytest.mark.parametrize("path", _experiment_files(), ids=lambda p: p.stem)
def test_every_shipped_experiment_file_validates(path):
    exp = load_experiment(path)
    assert exp.runs and exp.name == path.stem


@pytest.mark.parametrize("stem", PAPER_FILES)
def test_paper_files_keep_the_paper_setting(stem):
    exp = load_experiment(EXPERIMENTS / f"{stem}.toml")
    (config,) = exp.runs
    assert exp.name == config.name == stem
    assert exp.text == (EXPERIMENTS / f"{stem}.toml").read_text()
    assert config.grid.shape == [256, 256]
    assert config.grid.domain == [[0.0, 50.0], [-25.0, 25.0]]
    assert config.time.dt == 0.002


def test_sprouting_pair_differs_only_in_m_and_stepper():
    pde, ode = (load_experiment(EXPERIMENTS / f"{s}.toml").runs[0] for s in ("sprouting", "sprouting-ode"))
    assert (pde.params.M, ode.params.M) == (1.0, 0.0)
    assert isinstance(pde.stepper, SemiImplicitStepper) and isinstance(ode.stepper, PointwiseStepper)
    assert (pde.seed, pde.cells, pde.vegf) == (ode.seed, ode.cells, ode.vegf)  # same cells and noise for Fig 8


def test_tumour_file():
    (config,) = load_experiment(EXPERIMENTS / "tumour.toml").runs
    assert (config.params.mu, config.time.t_end) == (10.0, 30.0)
    assert isinstance(config.vegf, GaussianVegf) and config.vegf.centre == [50.0, 0.0]


@pytest.mark.parametrize("stem", FIGURE_FILES + ["paper-sweep"])
def test_figure_files_use_the_paper_grid_and_dt(stem):
    exp = load_experiment(EXPERIMENTS / f"{stem}.toml")
    assert exp.name == stem
    for config in exp.runs:
        assert (config.grid.shape, config.grid.domain) == ([256, 256], [[0.0, 50.0], [-25.0, 25.0]])
        assert config.time.dt == 0.002 and config.output.field_interval == 1.0


def _by(exp, **coords):
    (run,) = [r for r in exp.sweep.runs if all(r.coords[k] == v for k, v in coords.items())]
    return run.config


def test_figure_files_reproduce_the_single_scene_files():
    """The figure sweeps hold exactly the runs of the single-scene files (up to the experiment name)."""

    def same(a, b):
        return a.model_copy(update={"name": "x", "scene": "x"}) == b.model_copy(update={"name": "x", "scene": "x"})

    basic = load_experiment(EXPERIMENTS / "fig-1-4-basic.toml")
    assert basic.sweep.dims == ("case",) and basic.sweep.axes[0].labels == ("collision", "chemotaxis")
    for case in ("collision", "chemotaxis"):
        assert same(_by(basic, case=case), load_experiment(EXPERIMENTS / f"{case}.toml").runs[0])
    sprouting = load_experiment(EXPERIMENTS / "fig-5-8-sprouting.toml")
    assert same(_by(sprouting, M=0.0), load_experiment(EXPERIMENTS / "sprouting-ode.toml").runs[0])
    assert same(_by(sprouting, M=1.0), load_experiment(EXPERIMENTS / "sprouting.toml").runs[0])
    tumour = load_experiment(EXPERIMENTS / "fig-9-13-tumour.toml")
    assert [r.coords["mu"] for r in tumour.sweep.runs] == [1.0, 10.0, 100.0]
    assert same(_by(tumour, mu=10.0), load_experiment(EXPERIMENTS / "tumour.toml").runs[0])
    (long,) = load_experiment(EXPERIMENTS / "fig-10-tumour-long.toml").runs
    assert long.time.t_end == 62.0 and same(
        long.model_copy(update={"time": _by(tumour, mu=10.0).time}), _by(tumour, mu=10.0)
    )


def test_paper_sweep_axes():
    exp = load_experiment(EXPERIMENTS / "paper-sweep.toml")
    sweep = exp.sweep
    assert sweep.dims == ("mu", "M", "vegf", "seed") and sweep.shape == (3, 2, 3, 3) and len(exp.runs) == 54
    assert [a.labels for a in sweep.axes] == [(1.0, 10.0, 100.0), (0.0, 1.0), ("none", "linear", "tumour"), (0, 1, 2)]
    tumour = _by(exp, mu=10.0, M=1.0, vegf="tumour", seed=0)
    assert tumour == load_experiment(EXPERIMENTS / "tumour.toml").runs[0].model_copy(update={"name": "paper-sweep"})
    assert isinstance(_by(exp, mu=1.0, M=0.0, vegf="none", seed=2).stepper, PointwiseStepper)
    assert isinstance(_by(exp, mu=1.0, M=0.0, vegf="linear", seed=2).vegf, LinearVegf)
    assert len({r.run_id for r in sweep.runs}) == 54


def test_quick_file_is_small():
    exp = load_experiment(EXPERIMENTS / "quick.toml")
    (config,) = exp.runs
    assert (exp.scene, config.grid.shape, config.time.t_end) == ("tumour", [64, 64], 1.0)
    assert config.output.field_interval == 0.5


# --- loading -------------------------------------------------------------------------


def test_sections_override_the_scene(tmp_path):
    exp = load_experiment(write(tmp_path, TINY + "[params]\nmu = 100.0\n[vegf]\namplitude = 5.0\n"))
    (config,) = exp.runs
    assert config.params.mu == 100.0 and config.params.M == 1.0
    assert config.vegf.amplitude == 5.0 and config.vegf.rate == 0.001  # merged into the scene's profile
    assert (config.name, config.scene, config.seed) == ("tiny", "tumour", 0)


def test_every_config_section_is_an_experiment_section(tmp_path):
    """[reductions] (and any later RunConfig section) can be set in an experiment file."""
    exp = load_experiment(write(tmp_path, TINY + "[reductions]\nh_cutoff = false\n"))
    (config,) = exp.runs
    assert config.reductions.h_cutoff is False and config.reductions.field_region is True
    with pytest.raises(ConfigError, match="reductions"):
        load_experiment(write(tmp_path, TINY + "[reductions]\nh_cutof = false\n", "typo.toml"))


def test_other_vegf_kind_replaces_the_profile(tmp_path):
    (config,) = load_experiment(write(tmp_path, TINY + '[vegf]\nkind = "linear"\nslope = [1.0, 0.0]\n')).runs
    assert isinstance(config.vegf, LinearVegf) and config.vegf.slope == [1.0, 0.0]


def test_seed_and_description(tmp_path):
    text = TINY.replace('scene = "tumour"', 'scene = "tumour"\nseed = 7\ndescription = "why"')
    exp = load_experiment(write(tmp_path, text))
    assert (exp.runs[0].seed, exp.description) == (7, "why")


def _problems(tmp_path, text) -> str:
    with pytest.raises(ConfigError) as info:
        load_experiment(write(tmp_path, text))
    message = str(info.value)
    assert message.startswith(str(tmp_path / "exp.toml") + ": ")
    return message


def test_all_header_problems_are_reported_together(tmp_path):
    message = _problems(tmp_path, '[experiment]\nname = "a/b"\nscene = "tumor"\nsede = 1\n[parms]\n')
    assert "4 problems" in message
    assert "unknown section [parms] (did you mean [params]?)" in message
    assert "unknown key 'experiment.sede' (did you mean 'seed'?)" in message
    assert "'experiment.name'" in message and "'a/b'" in message
    assert "unknown scene 'tumor' (did you mean 'tumour'?)" in message


def test_sweep_section_must_declare_axes(tmp_path):
    message = _problems(tmp_path, TINY + "[sweep]\nmu = [1, 10]\n")
    assert "unknown key 'sweep.mu'" in message and "allowed keys here: axes, replicates, seeds" in message


@pytest.mark.parametrize("name", [".", "..", ".hidden", "a b", "tümour", ""])
def test_unsafe_names(tmp_path, name):
    assert "'experiment.name'" in _problems(tmp_path, TINY.replace('name = "tiny"', f'name = "{name}"'))


def test_section_must_be_a_table(tmp_path):
    assert "'params' must be a table" in _problems(tmp_path, "params = 3\n" + TINY)


def test_output_interval_must_be_a_multiple_of_dt(tmp_path):
    message = _problems(tmp_path, TINY.replace("cell_interval = 0.01", "cell_interval = 0.003"))
    assert "'output.cell_interval': expected a whole multiple of time.dt = 0.002, got 0.003" in message


def test_syntax_error_quotes_the_line(tmp_path):
    message = _problems(tmp_path, TINY.replace("t_end = 0.02", "t_end = = 0.02"))
    assert "line 8" in message and "t_end = = 0.02" in message


def test_non_utf8_file(tmp_path):
    path = tmp_path / "exp.toml"
    path.write_bytes(b'[experiment]\nname = "\xff"\n')
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_experiment(path)


# --- running -------------------------------------------------------------------------


def test_run_writes_one_file_per_run_with_the_experiment_text(tmp_path):
    path = write(tmp_path, TINY)
    (out,) = run_experiment_file(path, out_dir=tmp_path / "out")
    config = load_experiment(path).runs[0]
    assert out == tmp_path / "out" / f"{run_id(config)}.nc"
    ds = read_run(out)
    assert ds.attrs["status"] == "completed"
    assert ds.attrs["experiment_file_text"] == TINY
    assert ds.attrs["experiment_file_path"] == str(path.resolve())
    assert ds.attrs["config_json"] == config.to_json()


def test_default_output_is_results_name_under_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (out,) = run_experiment_file(write(tmp_path, TINY))
    assert out.parent == Path("results") / "tiny" and out.is_file()


def _count_runs(monkeypatch) -> list:
    calls = []
    real = simulate.run
    monkeypatch.setattr(simulate, "run", lambda config, **kw: calls.append(config) or real(config, **kw))
    return calls


def test_completed_results_are_skipped_unless_overwrite(tmp_path, monkeypatch):
    path = write(tmp_path, TINY)
    (out,) = run_experiment_file(path, out_dir=tmp_path)
    stamp = out.stat().st_mtime_ns
    calls = _count_runs(monkeypatch)
    run_experiment_file(path, out_dir=tmp_path)
    assert calls == [] and out.stat().st_mtime_ns == stamp
    run_experiment_file(path, out_dir=tmp_path, overwrite=True)
    assert len(calls) == 1


def test_unreadable_result_is_run_again(tmp_path, monkeypatch):
    path = write(tmp_path, TINY)
    out = tmp_path / f"{run_id(load_experiment(path).runs[0])}.nc"
    out.write_bytes(b"not netCDF")
    calls = _count_runs(monkeypatch)
    run_experiment_file(path, out_dir=tmp_path)
    assert len(calls) == 1 and read_run(out).attrs["status"] == "completed"


def test_failed_run_is_written_kept_and_retried_only_when_asked(tmp_path, monkeypatch):
    path = write(tmp_path, FAILING)
    (out,) = run_experiment_file(path, out_dir=tmp_path)
    ds = read_run(out)
    assert ds.attrs["status"] == "failed" and "outside" in ds.attrs["failure_reason"]
    assert ds.attrs["failure_step"] >= 0
    calls = _count_runs(monkeypatch)
    run_experiment_file(path, out_dir=tmp_path)
    assert calls == []  # a failure is a result: kept
    run_experiment_file(path, out_dir=tmp_path, retry_failed=True)
    assert len(calls) == 1


# --- limits (issue 11: inputs and faults) ----------------------------------------------


def test_size_limit_is_checked_before_parsing(tmp_path, monkeypatch):
    import angio_sweep.config.experiment_file as experiment

    at_limit = TINY + "#" * (experiment.MAX_FILE_BYTES - len(TINY.encode()) - 1) + "\n"
    assert len(at_limit.encode()) == experiment.MAX_FILE_BYTES
    assert load_experiment(write(tmp_path, at_limit, "at-limit.toml")).name == "tiny"
    monkeypatch.setattr(experiment.tomllib, "loads", lambda text: pytest.fail("parsed a file past the limit"))
    path = write(tmp_path, at_limit + "#", "past-limit.toml")
    with pytest.raises(ConfigError) as info:
        load_experiment(path)
    assert str(info.value) == (
        f"{path}: experiment file too large: {experiment.MAX_FILE_BYTES + 1} bytes; the limit "
        f"is 1048576 bytes (1 MiB), checked before parsing (experiment files hold settings, "
        f"not data)"
    )


def test_crlf_files_keep_the_text_read_text_gives(tmp_path):
    path = tmp_path / "exp.toml"
    path.write_bytes(TINY.replace("\n", "\r\n").encode())
    assert load_experiment(path).text == TINY


def _nested(depth: int):
    value: object = 1.0
    for _ in range(depth):
        value = [value]
    return value


def test_depth_limit(tmp_path):
    from angio_sweep.config.experiment_file import MAX_DEPTH
    from angio_sweep.sweep.experiment import experiment_from_document

    # the document's top level is depth 0, [params] 1, its value's lists 2..: 32 levels pass the reader
    ok = TINY + "[params]\nmu = " + "[" * (MAX_DEPTH - 1) + "]" * (MAX_DEPTH - 1) + "\n"
    message = _problems(tmp_path, ok)
    assert "'params.mu': expected a number" in message and "levels deep" not in message
    deep = TINY + "[params]\nmu = " + "[" * MAX_DEPTH + "]" * MAX_DEPTH + "\n"
    assert "nests arrays or tables more than 32 levels deep" in _problems(tmp_path, deep)
    # a document from elsewhere (the API, a property test) too, however deep: no RecursionError
    with pytest.raises(ConfigError, match="more than 32 levels deep"):
        experiment_from_document(
            {"experiment": {"name": "x", "scene": "tumour"}, "params": {"mu": _nested(100_000)}}, "doc.toml"
        )


@pytest.mark.parametrize(("seed", "ok"), [(2**63 - 1, True), (2**63, False), (10**40, False)])
def test_seed_bounds(tmp_path, seed, ok):
    from pydantic import ValidationError

    from angio_sweep.api import resolve_scene

    text = TINY.replace('scene = "tumour"', f'scene = "tumour"\nseed = {seed}')
    if ok:
        assert load_experiment(write(tmp_path, text)).runs[0].seed == seed
        assert resolve_scene("tumour", seed=seed).seed == seed
        return
    assert "'experiment.seed': expected an integer with 0 <= seed < 2**63" in _problems(tmp_path, text)
    with pytest.raises((ConfigError, ValidationError), match="0 <= seed < 2\\*\\*63"):
        resolve_scene("tumour", seed=seed)


def test_largest_seed_runs_and_is_written(tmp_path):
    """The seed that main accepted and then failed to write: 2**63 - 1 is the largest that round-trips."""
    path = write(tmp_path, TINY.replace('scene = "tumour"', f'scene = "tumour"\nseed = {2**63 - 1}'))
    (out,) = run_experiment_file(path, out_dir=tmp_path / "out")
    assert read_run(out).attrs["seed"] == 2**63 - 1


def test_description_limit(tmp_path):
    text = TINY.replace('scene = "tumour"', 'scene = "tumour"\ndescription = "' + "d" * 2000 + '"')
    assert len(load_experiment(write(tmp_path, text)).description) == 2000
    message = _problems(tmp_path, text.replace('"' + "d" * 2000, '"' + "d" * 2001))
    assert "'experiment.description': expected at most 2000 characters, got 2001" in message


def test_results_keep_a_bounded_copy_of_the_file(tmp_path):
    import hashlib

    from angio_sweep.sweep.provenance import MAX_TEXT_BYTES

    text = TINY + "".join(f"# note {i:06d} é\n" for i in range(10_000))  # 170 kB, non-ASCII
    path = write(tmp_path, text)
    (out,) = run_experiment_file(path, out_dir=tmp_path / "out")
    attrs = read_run(out).attrs
    assert len(attrs["experiment_file_text"].encode()) <= MAX_TEXT_BYTES
    assert text.startswith(attrs["experiment_file_text"]) and len(attrs["experiment_file_text"]) > 60_000
    assert attrs["experiment_file_sha256"] == hashlib.sha256(text.encode()).hexdigest()
    assert (attrs["experiment_file_bytes"], attrs["experiment_file_text_truncated"]) == (len(text.encode()), 1)
    assert out.stat().st_size < len(text.encode())  # the result does not carry the whole file
    small = tmp_path / "small"
    (out,) = run_experiment_file(write(tmp_path, TINY, "small.toml"), out_dir=small)
    attrs = read_run(out).attrs
    assert (attrs["experiment_file_text"], attrs["experiment_file_text_truncated"]) == (TINY, 0)


# --- memory -------------------------------------------------------------------------


def test_memory_estimate_covers_a_measured_run():
    """The estimate is above what a run allocates (tracemalloc peak), and not far above it."""
    import tracemalloc

    from angio_sweep.api import resolve_scene
    from angio_sweep.config import resources

    config = resolve_scene(
        "tumour",
        grid={"shape": [128, 128]},
        time={"t_end": 0.04},
        output={"field_interval": 0.002, "cell_interval": 0.002, "fields": ["f", "H"]},
    )
    # the same run once first: numba compiles each kernel on its first call, and its allocations are not the run's
    simulate.run(config)
    tracemalloc.start()
    try:
        ds = simulate.run(config)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert ds.attrs["status"] == "completed"
    estimate = resources.run_bytes(config) - resources.PROCESS_BYTES
    assert resources.field_snapshots(config) == 21
    assert peak < estimate < 2 * peak, (peak, estimate)


def test_runs_beyond_the_memory_are_refused_with_the_numbers(tmp_path, monkeypatch):
    from angio_sweep.config.resources import MEMORY_ENV

    text = (
        TINY.replace("shape = [16, 16]", "shape = [2048, 2048]")
        + '[[sweep.axes]]\nname = "g"\nkey = "grid.shape"\nvalues = [[16, 16], [2048, 2048]]\nlabels = [16, 2048]\n'
    )
    text = text.replace("[grid]\nshape = [2048, 2048]\n", "")
    monkeypatch.setenv(MEMORY_ENV, "1")
    message = _problems(tmp_path, text)
    assert message == (
        f"{tmp_path / 'exp.toml'}: 'grid.shape': a run on a 2048 x 2048 grid, 3 snapshots of f needs "
        f"about 1.94 GiB of memory (about 360 bytes per grid point, plus 16 per point per kept field "
        f"snapshot), and 1 GiB is available (ANGIO_SWEEP_MEMORY_GIB = 1); use a smaller grid, a longer "
        f"output.field_interval, or set ANGIO_SWEEP_MEMORY_GIB if the runs execute on computers with "
        f"more memory"
    )
    monkeypatch.setenv(MEMORY_ENV, "4")
    assert len(load_experiment(write(tmp_path, text)).runs) == 2
    monkeypatch.setenv(MEMORY_ENV, "lots")
    with pytest.raises(ConfigError) as info:  # the setting's fault, not the file's: no file named
        load_experiment(write(tmp_path, text))
    assert str(info.value) == "ANGIO_SWEEP_MEMORY_GIB: expected a number of GiB > 0, got 'lots'"


def test_machine_memory_is_the_physical_memory_or_a_smaller_cgroup_limit(monkeypatch):
    import os

    from angio_sweep.config import resources

    monkeypatch.delenv(resources.MEMORY_ENV, raising=False)
    physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    monkeypatch.setattr(resources, "_cgroup_limit", lambda: None)
    assert resources.machine_bytes() == (physical, "the physical memory")
    monkeypatch.setattr(resources, "_cgroup_limit", lambda: physical // 4)
    assert resources.machine_bytes() == (physical // 4, "the memory limit of the control group")


def test_a_device_that_never_ends_is_refused_without_reading_it():
    with pytest.raises(ConfigError) as info:
        load_experiment("/dev/zero")
    assert str(info.value) == "/dev/zero: expected a regular experiment file, got a device"


def test_fixed_point_options_are_rejected_for_other_pypde_solvers():
    from angio_sweep.api import resolve_scene

    config = resolve_scene("tumour", stepper={"name": "pypde", "solver": "crank-nicolson", "maxerror": 1e-10})
    assert config.stepper.maxerror == 1e-10 and config.stepper.maxiter == 100
    with pytest.raises(ConfigError, match=r"maxerror apply to the fixed-point solvers .* got solver 'euler'"):
        resolve_scene("tumour", stepper={"name": "pypde", "solver": "euler", "maxerror": 1e-10})
