"""A sphinx-gallery scraper for this project's figures.

The package draws every figure on its own canvas (``matplotlib.figure.Figure``,
never pyplot's global state), which sphinx-gallery's matplotlib scraper does not
see. This one shows, after each code block, the figures the example holds in a
variable and the image files (PNG) it holds as paths, such as those
``plot_folder`` returns.
"""

from __future__ import annotations

import shutil
from pathlib import Path

IMAGE_SUFFIXES = (".png", ".gif", ".jpg")


def _candidates(value):
    if isinstance(value, list | tuple):
        for item in value:
            yield from _candidates(item)
    else:
        yield value


def scrape(block, block_vars, gallery_conf):
    """Save each Figure and copy each image file new in this block; the reST that shows them."""
    from matplotlib.figure import Figure
    from sphinx_gallery.scrapers import figure_rst

    shown = block_vars.setdefault("angio_shown", [])  # the objects (not ids: a freed id is reused)
    images = []
    for value in list(block_vars["example_globals"].values()):
        for item in _candidates(value):
            if isinstance(item, Figure) and not any(item is s for s in shown):
                shown.append(item)
                path = next(block_vars["image_path_iterator"])
                item.savefig(path, dpi=100)
                images.append(path)
            elif isinstance(item, Path) and item.suffix in IMAGE_SUFFIXES and item.is_file() and item not in shown:
                shown.append(item)
                path = Path(next(block_vars["image_path_iterator"])).with_suffix(item.suffix)
                shutil.copyfile(item, path)
                images.append(str(path))
    return figure_rst(images, gallery_conf["src_dir"])
