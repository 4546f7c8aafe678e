"""``angio-sweep report``: real results folders (a sweep with a failed run, a Morris design with its indices, an
[explore] search, a stability study) reported and opened in a real browser (playwright driving the
distribution's chromium): every figure loads, the tables hold every run, failures show their reasons, text
from the folder is escaped, and the console stays clean. Bad folders are clean errors that write nothing.

The browser tests skip where chromium is not installed, except in CI (``CI=true``), where they fail:
``.ci/run`` installs chromium from the distribution's packages.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import textwrap
from pathlib import Path

import pytest
import xarray as xr
from conftest import tmpfs

from angio_sweep.cli import main as cli
from angio_sweep.report import REPORT_NAME
from angio_sweep.sweep.folder import read_manifest
from angio_sweep.sweep.runfile import check_run, run_path

HEAD = """
[experiment]
name = "{name}"
scene = "tumour"
"""
GRID = """
[grid]
shape = [16, 16]
"""

# one case blows up (dt = 0.05 is beyond the cells' explicit limit); the labels try to inject HTML
SWEEP = (
    GRID
    + """
[time]
t_end = 1.0
[output]
field_interval = 0.5
cell_interval = 0.5
[[sweep.axes]]
name = "case"
keys = ["params.mu", "time.dt"]
values = [[1.0, 0.01], [100.0, 0.01], [100.0, 0.05]]
labels = ["mu 1 <i>small</i>", "mu 100", "dt 0.05 <img src=x onerror=alert(1)>"]
"""
)

MORRIS = (
    GRID
    + """
[time]
t_end = 0.1
[sweep]
design = "morris"
samples = 2
seed = 0
[[sweep.ranges]]
key = "params.mu"
bounds = [1.0, 100.0]
scale = "log"
[[sweep.ranges]]
key = "params.a1"
"""
)

EXPLORE = (
    GRID
    + """
[time]
t_end = 0.2
[explore]
metric = "mean_x"
level = 0.65
key = "params.a1"
bracket = [1.0, 20.0]
scale = "log"
tol = 0.5
replicates = 1
max_probes = 4
"""
)

STUDY = """
[study]
kind = "stability"
steps = 5
budget = 60.0
[study.map]
dt = [1e-3, 5e-2]
grid = [16]
[[study.method]]
label = "semi-implicit"
stepper = { name = "semi-implicit" }
"""


def run_folder(root: Path, name: str, body: str, command: str = "run") -> Path:
    path = root / f"{name}.toml"
    path.write_text(textwrap.dedent(HEAD.format(name=name) + body))
    out = root / name
    assert cli.main([command, str(path), "--out", str(out), "--serial", "--quiet"]) in (0, 1)  # 1: a run failed
    return out


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("report")
    found = {
        "sweep": run_folder(root, "tiny-sweep", SWEEP),
        "morris": run_folder(root, "tiny-morris", MORRIS),
        "explore": run_folder(root, "tiny-explore", EXPLORE),
        "study": run_folder(root, "tiny-stability", STUDY, command="study"),
    }
    args = ["--metric", "mean_x", "leading_x", "--resamples", "50"]
    assert cli.main(["sensitivity", str(found["morris"]), *args]) == 0
    return found


REPORT_ARGS = {"sweep": [], "morris": ["--kind", "sensitivity"], "explore": ["--kind", "explore"], "study": []}


@pytest.fixture(scope="module")
def reports(folders) -> dict[str, Path]:
    out = {}
    for name, folder in folders.items():
        assert cli.main(["report", str(folder), *REPORT_ARGS[name]]) == 0
        out[name] = folder / REPORT_NAME
    return out


# --- in a browser --------------------------------------------------------------------------


def _chromium() -> str:
    """The distribution's chromium with playwright; a skip where absent, a failure in CI (.ci/run installs it)."""
    path = shutil.which("chromium")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        path = None
    if path is None:
        why = "chromium or playwright is not installed (apt-get install chromium; pip install -e '.[test]')"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"{why}: CI must run the browser tests (.ci/run installs chromium)")
        pytest.skip(why)
    return path


def test_without_chromium_ci_fails_and_elsewhere_skips(monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI must run the browser tests"):
        _chromium()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception, match="chromium or playwright is not installed"):
        _chromium()


@pytest.fixture(scope="module")
def browser():
    executable = _chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=executable)
        yield chromium
        chromium.close()


@contextlib.contextmanager
def opened(browser, path: Path):
    """The page at ``path`` after its load event, and every console error or uncaught exception it gave."""
    page = browser.new_page()
    errors: list[str] = []
    page.on(
        "console", lambda m: errors.append(f"console {m.type}: {m.text}") if m.type in ("error", "warning") else None
    )
    page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    page.on(
        "request", lambda r: errors.append(f"request: {r.url}") if not r.url.startswith(("file:", "data:")) else None
    )
    page.goto(path.as_uri(), wait_until="load")
    try:
        yield page, errors
    finally:
        page.close()


def rows(page, table: str) -> list[list[str]]:
    return page.eval_on_selector_all(
        f"table#{table} tbody tr", "trs => trs.map(tr => Array.from(tr.cells).map(td => td.textContent))"
    )


def images(page) -> list[dict]:
    return page.eval_on_selector_all(
        "img", "imgs => imgs.map(i => ({src: i.src.slice(0, 22), w: i.naturalWidth, done: i.complete}))"
    )


def check_figures(page, at_least: int) -> None:
    shown = images(page)
    assert len(shown) >= at_least
    assert all(i["done"] and i["w"] > 0 for i in shown), shown  # every figure decoded
    assert {i["src"] for i in shown} == {"data:image/png;base64,"}  # embedded: nothing to fetch
    assert page.eval_on_selector_all("figure", "f => f.length") == len(shown)
    ids = page.eval_on_selector_all("[id]", "e => e.map(x => x.id)")
    assert len(ids) == len(set(ids)), ids  # the table of contents' anchors are unambiguous


def test_sweep_report_in_a_browser(browser, folders, reports):
    folder = folders["sweep"]
    manifest = read_manifest(folder)
    with opened(browser, reports["sweep"]) as (page, errors):
        check_figures(page, at_least=8)  # per-run snapshots, H, trajectories, vegf; facets; metric plots
        runs = rows(page, "run-table")
        assert [r[0] for r in runs] == [r["run_id"] for r in manifest["runs"]]  # every run, in sweep order
        failed = [r for r in runs if r[2] == "failed"]
        assert len(failed) == 1 and failed[0][1].startswith("dt 0.05")
        reason = check_run(run_path(folder, failed[0][0]))["failure_reason"]
        assert reason and failed[0][-1] == " ".join(reason.split())  # the reason, as the run file has it
        assert page.eval_on_selector_all("tr.failed", "t => t.length") == 1
        assert len(rows(page, "metric-table")) == len(manifest["runs"])
        assert [r[1] for r in rows(page, "metric-table")] == [str(r["coords"]["case"]) for r in manifest["runs"]]
        # labels from the file are text, never markup: no <i> or stray <img> was made of them
        assert "dt 0.05 <img src=x onerror=alert(1)>" in page.inner_text("table#axes")
        assert page.eval_on_selector_all("td i, td img", "e => e.length") == 0
        provenance = dict(r for r in rows(page, "run-attributes"))
        assert provenance["angio_sweep_version"] and "git_commit" in provenance
        notes = page.inner_text("#figures ul.notes")
        assert "sensitivity" not in notes and "explore" not in notes  # no such tables in a plain sweep
        assert errors == []


def test_morris_report_shows_the_indices(browser, folders, reports):
    table = xr.open_dataset(folders["morris"] / "analysis" / "sensitivity.nc").load()
    manifest = read_manifest(folders["morris"])
    with opened(browser, reports["morris"]) as (page, errors):
        check_figures(page, at_least=2)  # a mu*-sigma chart per metric
        assert len(rows(page, "run-table")) == len(manifest["runs"]) == 6  # r (k + 1) = 2 x 3
        assert [r[2:4] for r in rows(page, "run-table")][:1] == [[f"{manifest['coordinates']['mu'][0]:.4g}", "5"]]
        shown = rows(page, "indices")
        assert len(shown) == table.sizes["metric"] * table.sizes["time"] * table.sizes["parameter"]
        assert {r[2] for r in shown} == {"mu", "a1"}
        assert errors == []


def test_explore_report_shows_each_search_and_probe(browser, folders, reports):
    table = xr.open_dataset(folders["explore"] / "analysis" / "explore.nc").load()
    with opened(browser, reports["explore"]) as (page, errors):
        check_figures(page, at_least=1)
        searches = rows(page, "explore-searches")
        assert [r[1] for r in searches] == table["outcome"].values.tolist()
        assert len(rows(page, "explore-probes")) == table.sizes["probe"]
        assert errors == []


def test_study_report_shows_its_table_and_charts(browser, folders, reports):
    with opened(browser, reports["study"]) as (page, errors):
        check_figures(page, at_least=1)  # the stability map
        assert len(rows(page, "run-table")) == 2
        assert len(rows(page, "study-row")) == 2  # one row per point of the map
        assert errors == []


# --- clean errors ----------------------------------------------------------------------------


def test_the_page_is_one_file_and_the_folder_keeps_its_figures(folders, reports):
    html = reports["sweep"].read_text()
    assert "<script" not in html and "http://" not in html and "https://" not in html
    assert "dt 0.05 &lt;img src=x onerror=alert(1)&gt;" in html and "<img src=x" not in html  # escaped
    assert not (folders["sweep"] / "figures").exists()  # drawn elsewhere and embedded
    assert [p.name for p in folders["sweep"].iterdir() if ".tmp" in p.name] == []


def test_a_folder_whose_runs_have_not_started_gets_a_page(folders, tmp_path, capsys):
    folder = tmp_path / "fresh"
    folder.mkdir()
    shutil.copy(folders["sweep"] / "sweep.json", folder)
    assert cli.main(["report", str(folder)]) == 0
    page = (folder / REPORT_NAME).read_text()
    assert "3 runs over case 3; 0 completed, 0 failed, 3 missing." in page
    assert page.count('<tr class="missing">') == 3 and "no readable run files" in page


def test_a_damaged_run_file_is_a_corrupt_row_with_its_reason(folders, tmp_path):
    folder = tmp_path / "damaged"
    shutil.copytree(folders["sweep"], folder, ignore=shutil.ignore_patterns(REPORT_NAME, "analysis"))
    first = read_manifest(folder)["runs"][0]["run_id"]
    data = run_path(folder, first).read_bytes()
    run_path(folder, first).write_bytes(data[: len(data) // 2])
    assert cli.main(["report", str(folder), "--kind", "facets", "metric"]) == 0
    page = (folder / REPORT_NAME).read_text()
    row = next(r for r in page.split("<tr") if first in r)
    assert 'class="corrupt"' in row and "not a readable netCDF file" in row
    assert page.count("<figure>") >= 2  # the other runs are still drawn and measured


@pytest.mark.parametrize("damage", ["truncated", "stale"])
def test_a_damaged_or_stale_sensitivity_table_is_named_not_shown(folders, tmp_path, damage):
    folder = tmp_path / "morris"
    shutil.copytree(folders["morris"], folder, ignore=shutil.ignore_patterns(REPORT_NAME))
    table = folder / "analysis" / "sensitivity.nc"
    if damage == "truncated":
        data = table.read_bytes()
        table.write_bytes(data[: len(data) // 2])
    else:  # a run gone since the table was written: the table no longer says what the runs say
        run_path(folder, read_manifest(folder)["runs"][0]["run_id"]).unlink()
    assert cli.main(["report", str(folder), "--kind", "facets"]) == 0
    page = (folder / REPORT_NAME).read_text()
    section = page.split('id="sensitivity"', 1)[1]
    assert "Not shown: " in section and "sensitivity.nc" in section
    assert 'id="indices"' not in page


def test_bad_folders_are_clean_errors(tmp_path, capsys):
    for target, why in (
        (tmp_path / "absent", "no such folder"),
        (tmp_path, "no sweep manifest"),
    ):
        assert cli.main(["report", str(target)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"error: {target}") and why in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def hidden(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(".") and p.is_file()]


def test_a_read_only_folder_and_a_full_disk_are_clean_errors(folders, capsys):
    source = folders["study"]
    with tmpfs("8m") as mount:
        folder = mount / "study"
        shutil.copytree(source, folder, ignore=shutil.ignore_patterns(REPORT_NAME))
        subprocess.run(["mount", "-o", "remount,ro", str(mount)], check=True)
        assert cli.main(["report", str(folder)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"error: cannot write {REPORT_NAME} in the results folder {folder}/: Read-only")
        assert "Traceback" not in err and not (folder / REPORT_NAME).exists()
        subprocess.run(["mount", "-o", "remount,rw", str(mount)], check=True)
        free = os.statvfs(mount).f_bavail * os.statvfs(mount).f_frsize
        (mount / "filler").write_bytes(b"\0" * (free - 4 * 4096))  # room for the index, not for the page
        assert cli.main(["report", str(folder)]) == 2
        err = capsys.readouterr().err
        assert f"in the results folder {folder}/: No space left on device; nothing was written" in err
        assert "Traceback" not in err and not (folder / REPORT_NAME).exists() and hidden(folder) == []
