"""Skeleton geometry of one 2-D frame (numpy): the kernels of the vessel metrics.

:mod:`angio_sweep.analysis.metrics` applies them to every frame of a run or a sweep, and its docstring
describes the estimators and what they read on shapes of known size.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from skimage.measure import label
from skimage.morphology import skeletonize

_NEIGHBOURS = np.array([[1, 1, 1], [1, 0, 1], [1, 1, 1]])
_END_LINKS = 4  # links over which a skeleton end's direction is taken


def skeleton(mask: np.ndarray) -> np.ndarray:
    """``skeletonize`` of a copy: np.vectorize hands over read-only views, which it refuses."""
    return skeletonize(np.array(mask, dtype=bool))


def _neighbour_count(skel: np.ndarray) -> np.ndarray:
    """Skeleton pixels among the 8 neighbours of each skeleton pixel (0 off the skeleton)."""
    return ndimage.convolve(skel.astype(np.int8), _NEIGHBOURS, mode="constant") * skel


def skeleton_length(skel: np.ndarray, mask: np.ndarray, dx: float, dy: float) -> float:
    """Length (length unit) of the skeleton ``skel`` of ``mask``; the estimator is in the doc of ``metrics``."""
    along_x = np.count_nonzero(skel[1:, :] & skel[:-1, :]) * dx
    along_y = np.count_nonzero(skel[:, 1:] & skel[:, :-1]) * dy
    a, b, c, d = skel[:-1, :-1], skel[1:, 1:], skel[1:, :-1], skel[:-1, 1:]
    diagonal = (np.count_nonzero(a & b & ~c & ~d) + np.count_nonzero(c & d & ~a & ~b)) * np.hypot(dx, dy)
    n = _neighbour_count(skel)
    pixels = ndimage.distance_transform_edt(mask) - 0.5  # to the boundary, in pixels
    return (
        along_x
        + along_y
        + diagonal
        + _tip_extensions(skel, pixels, n, dx, dy)
        + _blob_extensions(skel, mask, pixels, n, dx, dy)
    )


def _walk_in(skel: np.ndarray, end: tuple[int, int], links: int) -> tuple[int, int]:
    """The pixel up to ``links`` links into the skeleton from ``end``, stopping before a junction."""
    visited, here = {end}, end
    for _ in range(links):
        i, j = here
        near = [
            (p, q)
            for p in range(max(i - 1, 0), min(i + 2, skel.shape[0]))
            for q in range(max(j - 1, 0), min(j + 2, skel.shape[1]))
            if skel[p, q] and (p, q) not in visited
        ]
        if len(near) != 1:
            break
        here = near[0]
        visited.add(here)
    return here


def _tip_extensions(skel, pixels, n, dx: float, dy: float) -> float:
    """Length thinning cut off the skeleton's ends (pixels with one neighbour): ``pixels`` to the boundary times
    the length of a pixel along the skeleton's direction there, taken over its last ``_END_LINKS`` links (a
    thinned end often turns on its last link). On a square grid that length is h whatever the direction."""
    tips = skel & (n == 1)
    if dx == dy:  # no walk needed
        return float(pixels[tips].sum() * dx)
    total = 0.0
    for end in zip(*np.nonzero(tips)):
        di, dj = np.subtract(end, _walk_in(skel, end, _END_LINKS))
        total += pixels[end] * np.hypot(di * dx, dj * dy) / np.hypot(di, dj)
    return float(total)


def _blob_extensions(skel, mask, pixels, n, dx: float, dy: float) -> float:
    """Twice the distance to the boundary (length unit) of each isolated skeleton pixel: a blob's diameter."""
    alone = skel & (n == 0)
    if dx == dy or not alone.any():
        return float(2 * pixels[alone].sum() * dx)
    to_boundary = ndimage.distance_transform_edt(mask, sampling=(dx, dy)) - 0.5 * min(dx, dy)
    return float(2 * to_boundary[alone].sum())


def junction_count(skel: np.ndarray) -> int:
    """8-connected clusters of skeleton pixels with >= 3 skeleton neighbours."""
    return label(skel & (_neighbour_count(skel) >= 3), connectivity=2, return_num=True)[1]


def component_count(mask: np.ndarray) -> int:
    """8-connected components of a boolean 2-D array."""
    return label(mask, connectivity=2, return_num=True)[1]
