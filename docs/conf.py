"""Sphinx configuration of the angio-sweep documentation (built offline: no intersphinx)."""

import sys
from pathlib import Path

DOCS = Path(__file__).parent
sys.path.insert(0, str(DOCS / "_ext"))

import angio_sweep  # noqa: E402

project = "angio-sweep"
author = "the angio-sweep developers"
copyright = "2026, the angio-sweep developers"
release = angio_sweep.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinxarg.ext",
    "sphinx_gallery.gen_gallery",
    "angio_reference",
]

# the gallery: docs/gallery/*.py, executed at build (small grids, a few seconds each), one per plot kind
sphinx_gallery_conf = {
    "examples_dirs": "gallery",
    "gallery_dirs": "auto_gallery",
    "filename_pattern": r"/plot_",
    "image_scrapers": ("gallery_figures.scrape",),  # the package's figures are not pyplot's (docs/_ext)
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "line_numbers": False,
    "min_reported_time": 60,  # no per-example timings on the pages
    "reset_modules": (),
    "write_computation_times": False,
}

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "examples/README.md", "generated", "gallery", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 3

# numpy-style docstrings, with the types from the signatures' hints
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
autodoc_typehints = "description"
autodoc_member_order = "bysource"
autodoc_default_options = {}

smartquotes = False  # keep "--set" and quotes as typed (command lines are copied from the pages)
html_theme = "alabaster"
html_static_path = []
html_title = f"angio-sweep {release}"
