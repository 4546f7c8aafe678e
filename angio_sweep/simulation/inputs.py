"""What a run builds from its configuration: the VEGF profile as the kernels take it, the seeded
random streams, the initial cells."""

from __future__ import annotations

import numpy as np

from ..config.schema import GaussianVegf, LinearVegf, NoVegf, RunConfig
from ..model.cell_kernels import VEGF_GAUSSIAN, VEGF_LINEAR, VEGF_NONE, vegf_many

# --- VEGF ----------------------------------------------------------------------------


def vegf_code(vegf) -> tuple[int, np.ndarray]:
    """Kernel encoding (kind code, parameter vector) of a VEGF profile."""
    if isinstance(vegf, NoVegf):
        return VEGF_NONE, np.zeros(1)
    if isinstance(vegf, LinearVegf):
        return VEGF_LINEAR, np.array([vegf.offset, *vegf.slope], float)
    if isinstance(vegf, GaussianVegf):
        return VEGF_GAUSSIAN, np.array([vegf.amplitude, vegf.rate, *vegf.centre], float)
    raise TypeError(f"unknown VEGF profile {vegf!r}")


def vegf_field(vegf, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """c and grad c (exact) at ``points`` of shape (P, d)."""
    points = np.ascontiguousarray(points, dtype=float)
    kind, vprm = vegf_code(vegf)
    values = np.empty(points.shape[0])
    grads = np.empty_like(points)
    vegf_many(points, kind, vprm, values, grads)
    return values, grads


# --- randomness and initial cells ----------------------------------------------------


def rng_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent (initial draw, noise) generators from one seed.

    Separate streams mean that runs which differ only in a deterministic setting
    (M, mu, the stepper, explicit vs drawn cells) see the same draw and noise.
    """
    init_seq, noise_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(init_seq), np.random.default_rng(noise_seq)


def initial_cells(config: RunConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Initial positions and polarities, each of shape (N, d)."""
    cells = config.cells
    n, d = cells.count, config.dim
    # draw both always, so that giving one explicitly does not shift the other's stream
    x = np.asarray(cells.position_mean) + np.asarray(cells.position_std) * rng.standard_normal((n, d))
    q = np.asarray(cells.polarity_mean) + np.asarray(cells.polarity_std) * rng.standard_normal((n, d))
    if cells.x_floor is not None:
        x[:, 0] = np.where(x[:, 0] < config.grid.domain[0][0], cells.x_floor, x[:, 0])
    if cells.positions is not None:
        x = np.array(cells.positions, dtype=float)
    if cells.polarities is not None:
        q = np.array(cells.polarities, dtype=float)
    lo = np.array([a[0] for a in config.grid.domain])
    hi = np.array([a[1] for a in config.grid.domain])
    if cells.boundary != "none":
        x = np.where(x < lo, 2 * lo - x, x)
        x = np.where(x > hi, 2 * hi - x, x)
        x = np.clip(x, lo, hi)
    return np.ascontiguousarray(x), np.ascontiguousarray(q)
