"""A plain numpy reference of the cell model, for tests only.

Written from the specification (docs/model.md; eqs 2.1-2.7, time steps 3.1-3.3, noise 3.5 and erratum 5,
walls erratum 6), not from ``cell_kernels``: vectorised over cells, named
parameters (a dict) instead of a positional array, no shared helpers. It is slow
and meant to be obvious; the tests hold the compiled kernels and ``NoiseSource``
to it on random states.

The one thing the specification leaves to the implementation is how f and grad f are taken
at a cell (gap 7: "interpolate"). The convention this project uses, restated here
independently:

- f lives at cell centres ``lo + (i + 1/2) dx``; f at a point is the multilinear
  interpolant of the 2^d surrounding centres; outside the outermost centres each
  coordinate is held at the outermost centre (constant extrapolation).
- grad f at a point is the same multilinear interpolant of the nodal central
  differences ``(f[i+1] - f[i-1]) / (2 dx)``, where the missing neighbour beyond a
  wall is the node itself (the mirror ghost of the zero-flux boundary).

So f is exact for multilinear f (1, x, y, xy, ...) and grad f is exact for
quadratics, wherever the stencil touches no wall node.
"""

from __future__ import annotations

import itertools

import numpy as np

VEGF_KINDS = {0: "none", 1: "linear", 2: "gaussian", "none": "none", "linear": "linear", "gaussian": "gaussian"}
BOUNDARY_KINDS = {0: "reflect", 1: "clamp", 2: "none", "reflect": "reflect", "clamp": "clamp", "none": "none"}


def vegf(points, kind, vprm):
    """c and grad c at ``points`` (P, d).

    linear:   c = vprm[0] + sum_a vprm[1 + a] x_a
    gaussian: c = vprm[0] exp(-vprm[1] |x - centre|^2), centre = vprm[2:2 + d]
    """
    x = np.atleast_2d(np.asarray(points, float))
    p, d = x.shape
    kind = VEGF_KINDS[kind]
    vprm = np.asarray(vprm, float)
    if kind == "none":
        return np.zeros(p), np.zeros((p, d))
    if kind == "linear":
        slope = vprm[1 : 1 + d]
        return vprm[0] + x @ slope, np.broadcast_to(slope, (p, d)).copy()
    amplitude, rate, centre = vprm[0], vprm[1], vprm[2 : 2 + d]
    u = x - centre
    c = amplitude * np.exp(-rate * np.sum(u * u, axis=1))
    return c, -2.0 * rate * u * c[:, None]


def g1(r, d_core, d_neutral, d_adh, d_reach, F_rep, F_att):
    """Eq. 2.6 with erratum 3, vectorised; negative repels."""
    r = np.asarray(r, float)
    return np.select(
        [r < d_core, r < d_neutral, r < d_adh, r < d_reach],
        [
            F_rep * (r - d_core) / d_core,
            0.0 * r,
            F_att * (r - d_neutral) / (d_adh - d_neutral),
            F_att * (d_reach - r) / (d_reach - d_adh),
        ],
        0.0 * r,
    )


def nodal_gradient(f, dx):
    """Central differences of the d-dim array ``f`` at every node; mirror ghost at walls."""
    grads = []
    for a in range(f.ndim):
        n = f.shape[a]
        if n == 1:
            grads.append(np.zeros_like(f))
            continue
        padded = np.concatenate([np.take(f, [0], axis=a), f, np.take(f, [n - 1], axis=a)], axis=a)
        up = np.take(padded, np.arange(2, n + 2), axis=a)
        down = np.take(padded, np.arange(0, n), axis=a)
        grads.append((up - down) / (2.0 * dx[a]))
    return grads


def interpolate(f, lo, dx, points):
    """f and grad f at ``points`` (P, d) from the cell-centred d-dim array ``f``."""
    f = np.asarray(f, float)
    x = np.atleast_2d(np.asarray(points, float))
    p, d = x.shape
    assert f.ndim == d
    lo = np.asarray(lo, float)[:d]
    dx = np.asarray(dx, float)[:d]
    shape = np.array(f.shape)
    # fractional node coordinate, held inside [0, n - 1]
    s = np.clip((x - lo) / dx - 0.5, 0.0, shape - 1)
    base = np.minimum(np.floor(s), np.maximum(shape - 2, 0)).astype(int)
    frac = s - base
    grads = nodal_gradient(f, dx)
    value = np.zeros(p)
    grad = np.zeros((p, d))
    for corner in itertools.product((0, 1), repeat=d):
        corner = np.array(corner)
        weight = np.prod(np.where(corner == 1, frac, 1.0 - frac), axis=1)
        idx = tuple(np.minimum(base[:, a] + corner[a], shape[a] - 1) for a in range(d))
        value += weight * f[idx]
        for a in range(d):
            grad[:, a] += weight * grads[a][idx]
    return value, grad


def velocity(x, q, f, lo, dx, prm):
    """dx/dt of eq. 2.1 for all cells: phi(f) (qhat + sum_j g1(r_ij) e_ij) - a2 grad f."""
    x = np.asarray(x, float)
    q = np.asarray(q, float)
    f_at, grad_f = interpolate(f, lo, dx, x)
    phi = prm["a1"] * np.exp(-4.0 * f_at)
    qn = np.linalg.norm(q, axis=1)
    qhat = np.divide(q, qn[:, None], out=np.zeros_like(q), where=qn[:, None] > 0)
    diff = x[None, :, :] - x[:, None, :]  # diff[i, j] = x_j - x_i
    r = np.linalg.norm(diff, axis=-1)
    pair = (r > 0) & ~np.eye(len(x), dtype=bool)  # coincident cells have no direction: skipped
    g = np.where(
        pair, g1(r, prm["d_core"], prm["d_neutral"], prm["d_adh"], prm["d_reach"], prm["F_rep"], prm["F_att"]), 0.0
    )
    unit = np.divide(diff, r[..., None], out=np.zeros_like(diff), where=pair[..., None])
    force = np.sum(g[..., None] * unit, axis=1)
    return phi[:, None] * (qhat + force) - prm["a2"] * grad_f


def walls(x, dom_lo, dom_hi, boundary):
    """Erratum 6: reflect (mirror at the wall, then clip), clamp, or leave."""
    x = np.array(x, float)
    lo = np.asarray(dom_lo, float)
    hi = np.asarray(dom_hi, float)
    kind = BOUNDARY_KINDS[boundary]
    if kind == "none":
        return x
    if kind == "reflect":
        x = np.where(x < lo, 2.0 * lo - x, np.where(x > hi, 2.0 * hi - x, x))
    return np.clip(x, lo, hi)


def step(x, q, zeta, xi, f, lo, dx, dom_lo, dom_hi, prm, vegf_kind, vprm, boundary, dt, decay, scale):
    """One step of eqs 3.1-3.3 (docs/model.md, section 2); returns (x, q, zeta, velocity) at n+1 (velocity at n).

    1. x^{n+1} = walls(x^n + dt v(x^n, q^n, f^n))
    2. zeta^n  = decay zeta^{n-1} + scale xi
    3. q^{n+1} = q^n + dt (M_q (q0^2 - |q^n|^2) q^n + a3 grad c(x^n) + zeta^n) + a4 (x^{n+1} - x^n)

    with x^{n+1} the position after the wall rule: the alignment follows the
    cell's actual displacement.
    """
    x = np.asarray(x, float)
    q = np.asarray(q, float)
    v = velocity(x, q, f, lo, dx, prm)
    x_new = walls(x + dt * v, dom_lo, dom_hi, boundary)
    zeta_new = decay * np.asarray(zeta, float) + scale * np.asarray(xi, float)
    _, grad_c = vegf(x, vegf_kind, vprm)
    q2 = np.sum(q * q, axis=1, keepdims=True)
    relax = prm["M_q"] * (prm["q0"] ** 2 - q2) * q
    q_new = q + dt * (relax + prm["a3"] * grad_c + zeta_new) + prm["a4"] * (x_new - x)
    return x_new, q_new, zeta_new, v


def noise_path(kind, amplitude, alpha, dt, n_steps, rng, shape, dt_ref=0.002, dt_path=0.0005):
    """zeta^1 .. zeta^n (array (n_steps, *shape)) from zeta^0 = 0.

    paper (3.5): zeta^n = (1 - alpha) zeta^{n-1} + amplitude sqrt(dt) N(0, 1), one normal per step.
    ou (erratum 5): Euler-Maruyama of d zeta = -theta zeta dt + amplitude dW, theta = alpha / dt_ref,
    with the Brownian path W drawn on the lattice dt_path in time order; one step of dt takes the
    increment W(t_n) - W(t_{n-1}), the sum of dt / dt_path lattice increments.
    """
    shape = tuple(shape)
    zeta = np.zeros(shape)
    out = np.empty((n_steps, *shape))
    if kind == "paper":
        normals = rng.standard_normal((n_steps, *shape))
        for n in range(n_steps):
            zeta = (1.0 - alpha) * zeta + amplitude * np.sqrt(dt) * normals[n]
            out[n] = zeta
        return out
    if kind != "ou":
        raise ValueError(kind)
    per_step = int(round(dt / dt_path))
    lattice = np.sqrt(dt_path) * rng.standard_normal((n_steps * per_step, *shape))
    brownian = np.concatenate([np.zeros((1, *shape)), np.cumsum(lattice, axis=0)])
    theta = alpha / dt_ref
    for n in range(n_steps):
        d_w = brownian[(n + 1) * per_step] - brownian[n * per_step]
        zeta = zeta - theta * zeta * dt + amplitude * d_w
        out[n] = zeta
    return out
