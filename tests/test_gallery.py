"""The gallery's examples (docs/gallery/plot_*.py) run as they are and draw what they say: each is run
here as Sphinx runs it, in a fresh namespace, and must leave a figure or image files behind."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest
from matplotlib.figure import Figure

GALLERY = Path(__file__).resolve().parents[1] / "docs" / "gallery"
EXAMPLES = sorted(GALLERY.glob("plot_*.py"))


def test_there_is_an_example_per_plot_kind():
    from angio_sweep.plotting.folder import KINDS

    named = {p.stem.removeprefix("plot_").replace("_", "-") for p in EXAMPLES}
    assert named == {"h" if k == "H" else k for k in KINDS}


@pytest.mark.slow
@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_a_gallery_example_runs_and_draws(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # the examples' tempfile folders
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)  # read TMPDIR again
    names = runpy.run_path(str(path), run_name="__main__")
    figures = [v for v in names.values() if isinstance(v, Figure)]
    files = [p for v in names.values() if isinstance(v, list) for p in v if isinstance(p, Path)]
    assert figures or files, f"{path.name} draws nothing"
    assert all(p.is_file() and p.stat().st_size > 0 for p in files)
