"""Compiled kernels for the cells: interpolation, VEGF, and one step of eqs 3.1-3.3.

Cells are arrays of shape (N, d). Fields are 3-D arrays (any strides) of
cell-centred grids, padded with unit axes like in ``field_kernels``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True)

VEGF_NONE, VEGF_LINEAR, VEGF_GAUSSIAN = 0, 1, 2
BOUNDARY_CODES = {"reflect": 0, "clamp": 1, "none": 2}

# order of the entries of the ``prm`` array given to cell_step
CELL_PARAM_ORDER = ("a1", "a2", "a3", "a4", "M_q", "q0", "d_core", "d_neutral", "d_adh", "d_reach", "F_rep", "F_att")


@_jit
def vegf_at(x, kind, vprm, grad):
    """c(x) and its exact gradient (written into ``grad``) for one point.

    linear: vprm = [offset, slope_0, ..]; gaussian: vprm = [amplitude, rate, centre_0, ..].
    """
    d = x.shape[0]
    if kind == VEGF_LINEAR:
        c = vprm[0]
        for a in range(d):
            c += vprm[1 + a] * x[a]
            grad[a] = vprm[1 + a]
        return c
    if kind == VEGF_GAUSSIAN:
        r2 = 0.0
        for a in range(d):
            r2 += (x[a] - vprm[2 + a]) ** 2
        c = vprm[0] * np.exp(-vprm[1] * r2)
        for a in range(d):
            grad[a] = -2.0 * vprm[1] * (x[a] - vprm[2 + a]) * c
        return c
    for a in range(d):
        grad[a] = 0.0
    return 0.0


@_jit
def vegf_many(points, kind, vprm, values, grads):
    for i in range(points.shape[0]):
        values[i] = vegf_at(points[i], kind, vprm, grads[i])


@_jit
def g1(r, d_core, d_neutral, d_adh, d_reach, f_rep, f_att):
    """Interaction strength (2.6) with erratum 3; negative values repel."""
    if r < d_core:
        return f_rep * (r - d_core) / d_core
    if r < d_neutral:
        return 0.0
    if r < d_adh:
        return f_att * (r - d_neutral) / (d_adh - d_neutral)
    if r < d_reach:
        return f_att * (d_reach - r) / (d_reach - d_adh)
    return 0.0


@_jit
def _axis_stencil(xa, lo, dx, n):
    """Lower index and weight of the upper neighbour for linear interpolation.

    Cell-centred: points at lo + (i + 1/2) dx. Outside the outermost centres the
    value is held constant (consistent with the zero-flux boundary).
    """
    if n == 1:
        return 0, 0.0
    s = (xa - lo) / dx - 0.5
    i0 = int(np.floor(s))
    if i0 < 0:
        return 0, 0.0
    if i0 >= n - 1:
        return n - 2, 1.0
    return i0, s - i0


@_jit
def _nodal_gradient(f, i, j, k, shape, dx, axis):
    """Central difference of 3-D ``f`` at (i, j, k) along ``axis`` (mirror ghost at walls)."""
    n = shape[axis]
    if n == 1:
        return 0.0
    idx = (i, j, k)[axis]
    di = 1 if axis == 0 else 0
    dj = 1 if axis == 1 else 0
    dk = 1 if axis == 2 else 0
    up = f[i + di, j + dj, k + dk] if idx < n - 1 else f[i, j, k]
    down = f[i - di, j - dj, k - dk] if idx > 0 else f[i, j, k]
    return (up - down) / (2.0 * dx[axis])


@_jit
def interpolate_field(f, shape, lo, dx, x, grad_out):
    """Multilinear interpolation of f and of its nodal central-difference gradient at x."""
    d = x.shape[0]
    i0 = np.zeros(3, np.int64)
    t = np.zeros(3)
    for a in range(3):
        if a < d:
            i0[a], t[a] = _axis_stencil(x[a], lo[a], dx[a], shape[a])
    value = 0.0
    for a in range(d):
        grad_out[a] = 0.0
    for c0 in range(2):
        w0 = t[0] if c0 else 1.0 - t[0]
        if w0 == 0.0:
            continue
        for c1 in range(2):
            w1 = t[1] if c1 else 1.0 - t[1]
            if w1 == 0.0:
                continue
            for c2 in range(2):
                w2 = t[2] if c2 else 1.0 - t[2]
                if w2 == 0.0:
                    continue
                i, j, k = i0[0] + c0, i0[1] + c1, i0[2] + c2
                w = w0 * w1 * w2
                value += w * f[i, j, k]
                for a in range(d):
                    grad_out[a] += w * _nodal_gradient(f, i, j, k, shape, dx, a)
    return value


@_jit
def cell_velocity(x, q, f, shape, lo, dx, prm, velocity):
    """Right-hand side of eq. 2.1 for every cell, written into ``velocity``."""
    n, d = x.shape
    a1, a2 = prm[0], prm[1]
    d_core, d_neutral, d_adh, d_reach, f_rep, f_att = prm[6], prm[7], prm[8], prm[9], prm[10], prm[11]
    grad_f = np.empty(d)
    for i in range(n):
        f_i = interpolate_field(f, shape, lo, dx, x[i], grad_f)
        phi = a1 * np.exp(-4.0 * f_i)
        qn = 0.0
        for a in range(d):
            qn += q[i, a] * q[i, a]
        qn = np.sqrt(qn)
        for a in range(d):
            velocity[i, a] = q[i, a] / qn if qn > 0 else 0.0
        for j in range(n):
            if j == i:
                continue
            r = 0.0
            for a in range(d):
                r += (x[j, a] - x[i, a]) ** 2
            r = np.sqrt(r)
            if r == 0.0:
                continue  # coincident cells: no defined direction
            g = g1(r, d_core, d_neutral, d_adh, d_reach, f_rep, f_att)
            if g != 0.0:
                for a in range(d):
                    velocity[i, a] += g * (x[j, a] - x[i, a]) / r
        for a in range(d):
            velocity[i, a] = phi * velocity[i, a] - a2 * grad_f[a]


@_jit
def wall(v, lo, hi, boundary):
    """One coordinate through the wall rule (erratum 6): reflect (0), clamp (1) or leave (2).

    reflect mirrors a coordinate past a wall at that wall (and clips what is still
    outside, a step longer than the domain); clamp puts it on the wall.
    """
    if boundary == 2:
        return v
    if boundary == 0:
        if v < lo:
            v = 2.0 * lo - v
        elif v > hi:
            v = 2.0 * hi - v
    return min(max(v, lo), hi)


@_jit
def keep_in_domain(x, dom_lo, dom_hi, boundary):
    """Reflect (0), clamp (1) or leave (2) positions outside the domain box, in place."""
    n, d = x.shape
    for i in range(n):
        for a in range(d):
            x[i, a] = wall(x[i, a], dom_lo[a], dom_hi[a], boundary)


@_jit
def cell_step(x, q, zeta, xi, f, shape, lo, dx, dom_lo, dom_hi, prm, vkind, vprm, boundary, dt, decay, scale, velocity):
    """One step of eqs 3.1-3.3 (with erratum 2: a3 on grad c, a4 on dx/dt), in place.

    In the order of docs/model.md, section 2, for each cell (all right-hand sides at the old state n):

    1. x^{n+1} = wall(x^n + dt * v), v = dx/dt of eq. 2.1 at (x^n, q^n, f^n);
    2. zeta^n = decay * zeta^{n-1} + scale * xi (3.5 or its OU form);
    3. q^{n+1} = q^n + dt (M_q (q0^2 - |q^n|^2) q^n + a3 grad c(x^n) + zeta^n) + a4 (x^{n+1} - x^n).

    Alignment convention: x^{n+1} in step 3 is the position *after* the wall rule,
    so the a4 term aligns the polarity with the cell's actual displacement (a cell
    pushed into a clamping wall does not move, and gets no alignment along the
    wall normal; a reflected cell aligns with its reflected motion). Away from the
    walls this is a4 * dt * v. ``velocity`` receives v (eq. 2.1 at the old state,
    before any wall correction).
    """
    n, d = x.shape
    a3, a4, m_q, q0 = prm[2], prm[3], prm[4], prm[5]
    cell_velocity(x, q, f, shape, lo, dx, prm, velocity)
    grad_c = np.empty(d)
    for i in range(n):
        vegf_at(x[i], vkind, vprm, grad_c)
        q2 = 0.0
        for a in range(d):
            q2 += q[i, a] * q[i, a]
        relax = m_q * (q0 * q0 - q2)
        for a in range(d):
            x_new = wall(x[i, a] + dt * velocity[i, a], dom_lo[a], dom_hi[a], boundary)
            zeta[i, a] = decay * zeta[i, a] + scale * xi[i, a]
            q[i, a] += dt * (relax * q[i, a] + a3 * grad_c[a] + zeta[i, a]) + a4 * (x_new - x[i, a])
            x[i, a] = x_new
