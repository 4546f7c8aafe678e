"""Compiled kernels for the cells: interpolation, VEGF, and one step of eqs 3.1-3.3.

Cells are arrays of shape (N, d). Fields are 3-D arrays (any strides) of
cell-centred grids, padded with unit axes like in ``field_kernels``.

How the cells read f and grad f between grid points follows the field's order
(``stencil``): order 2, multilinear interpolation of f and of its nodal central
differences; order 4, tensor-product cubic (Lagrange, 4 nodes an axis) interpolation
of f and of its nodal fourth-order differences, with the mirror ghosts of the field's
Neumann walls (f continued evenly across a wall, so grad f oddly along that axis).

``cell_step`` takes the run's fixed inputs packed into three arrays built once per
run (``step_arrays``): its positional form took 18 arguments, and numba checks the
type of each argument on every call from Python (about 0.05-0.1 us each), which the
packed form spares without a record type (a namedtuple of arrays costs about 20 us a
call to unbox). ``angio-sweep bench --kernel-args`` times both forms in one process.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True)

VEGF_NONE, VEGF_LINEAR, VEGF_GAUSSIAN = 0, 1, 2
BOUNDARY_CODES = {"reflect": 0, "clamp": 1, "none": 2}

# order of the entries of the ``prm`` array given to cell_velocity
CELL_PARAM_ORDER = ("a1", "a2", "a3", "a4", "M_q", "q0", "d_core", "d_neutral", "d_adh", "d_reach", "F_rep", "F_att")
# cell_step's ``prm``: the cell parameters, then the time step and the noise's per-step decay and scale
STEP_PARAM_ORDER = CELL_PARAM_ORDER + ("dt", "decay", "scale")
# cell_step's ``codes``: the grid's shape (3 axes), the VEGF profile, the wall rule, the field's space order
CODE_ORDER = ("n0", "n1", "n2", "vegf_kind", "boundary", "space_order")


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
def _mirror(i, n):
    """The node a ghost index i (-2 <= i <= n + 1) stands for (the even continuation across a wall; as stencil.mirror)."""
    if i < 0:
        return -1 - i
    if i >= n:
        return 2 * n - 1 - i
    return i


@_jit
def _along(f, i, j, k, axis, q):
    if axis == 0:
        return f[q, j, k]
    if axis == 1:
        return f[i, q, k]
    return f[i, j, q]


@_jit
def _nodal_gradient4(f, i, j, k, shape, dx, axis):
    """Fourth-order central difference (1, -8, 0, 8, -1) / (12 dx) of 3-D ``f`` at (i, j, k) along ``axis``, mirror ghosts."""
    n = shape[axis]
    if n == 1:
        return 0.0
    idx = i if axis == 0 else (j if axis == 1 else k)
    near = _along(f, i, j, k, axis, _mirror(idx + 1, n)) - _along(f, i, j, k, axis, _mirror(idx - 1, n))
    far = _along(f, i, j, k, axis, _mirror(idx + 2, n)) - _along(f, i, j, k, axis, _mirror(idx - 2, n))
    return (8.0 * near - far) / (12.0 * dx[axis])


@_jit
def _cubic_weights(t, w):
    """Lagrange weights of the nodes -1, 0, 1, 2 at 0 <= t <= 1 (exact for cubics)."""
    w[0] = -t * (t - 1.0) * (t - 2.0) / 6.0
    w[1] = (t + 1.0) * (t - 1.0) * (t - 2.0) / 2.0
    w[2] = -(t + 1.0) * t * (t - 2.0) / 2.0
    w[3] = (t + 1.0) * t * (t - 1.0) / 6.0


@_jit
def interpolate_field4(f, shape, lo, dx, x, grad_out):
    """Tensor-product cubic interpolation of f and of its nodal fourth-order gradient at x.

    Cell-centred nodes at lo + (i + 1/2) dx; a position beyond the outermost nodes
    reads the mirror ghosts (f even across the wall, grad f odd along the wall's
    axis), and one beyond a wall is held at the wall. Exact for tensor cubics
    within the grid; the gradient is fourth order.
    """
    d = x.shape[0]
    base = np.zeros(3, np.int64)
    w = np.zeros((3, 4))
    for a in range(3):
        if a < d and shape[a] > 1:
            s = (x[a] - lo[a]) / dx[a] - 0.5
            s = min(max(s, -0.5), shape[a] - 0.5)
            i0 = int(np.floor(s))
            base[a] = i0 - 1
            _cubic_weights(s - i0, w[a])
        else:
            w[a, 0] = 1.0
    value = 0.0
    for a in range(d):
        grad_out[a] = 0.0
    for c0 in range(4):
        w0 = w[0, c0]
        if w0 == 0.0:
            continue
        i = base[0] + c0
        mi = _mirror(i, shape[0])
        s0 = 1.0 if mi == i else -1.0
        for c1 in range(4):
            w1 = w[1, c1]
            if w1 == 0.0:
                continue
            j = base[1] + c1
            mj = _mirror(j, shape[1])
            s1 = 1.0 if mj == j else -1.0
            for c2 in range(4):
                w2 = w[2, c2]
                if w2 == 0.0:
                    continue
                k = base[2] + c2
                mk = _mirror(k, shape[2])
                s2 = 1.0 if mk == k else -1.0
                wt = w0 * w1 * w2
                value += wt * f[mi, mj, mk]
                for a in range(d):
                    sign = s0 if a == 0 else (s1 if a == 1 else s2)
                    grad_out[a] += wt * sign * _nodal_gradient4(f, mi, mj, mk, shape, dx, a)
    return value


@_jit
def sense_field(f, shape, lo, dx, x, grad_out, order):
    """f and grad f at x as the cells read them, for the field's space order (2 or 4)."""
    if order == 4:
        return interpolate_field4(f, shape, lo, dx, x, grad_out)
    return interpolate_field(f, shape, lo, dx, x, grad_out)


@_jit
def cell_velocity(x, q, f, shape, lo, dx, prm, velocity, order=2):
    """Right-hand side of eq. 2.1 for every cell, written into ``velocity`` (f sensed at ``order``)."""
    n, d = x.shape
    a1, a2 = prm[0], prm[1]
    d_core, d_neutral, d_adh, d_reach, f_rep, f_att = prm[6], prm[7], prm[8], prm[9], prm[10], prm[11]
    grad_f = np.empty(d)
    for i in range(n):
        f_i = sense_field(f, shape, lo, dx, x[i], grad_f, order)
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
def _cell_step_body(
    x, q, zeta, xi, f, shape, lo, dx, dom_lo, dom_hi, prm, vkind, vprm, boundary, dt, decay, scale, velocity, order
):
    """One step of eqs 3.1-3.3 (with erratum 2: a3 on grad c, a4 on dx/dt), in place; ``cell_step`` unpacked.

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
    cell_velocity(x, q, f, shape, lo, dx, prm, velocity, order)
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


@_jit
def cell_step(x, q, zeta, xi, velocity, f, geom, codes, prm, vprm):
    """One step of eqs 3.1-3.3 for every cell, in place (see ``_cell_step_body``).

    State: x, q, zeta (N, d), this step's noise draw xi, ``velocity`` (receives v^n),
    f (3-D). The run's fixed inputs, from ``step_arrays``: ``geom`` (4, 3) holds the
    grid's lower corner and spacing and the domain's lower and upper corners;
    ``codes`` the integers of CODE_ORDER; ``prm`` the floats of STEP_PARAM_ORDER;
    ``vprm`` the VEGF profile's parameters.
    """
    _cell_step_body(
        x,
        q,
        zeta,
        xi,
        f,
        codes[:3],
        geom[0],
        geom[1],
        geom[2],
        geom[3],
        prm,
        codes[3],
        vprm,
        codes[4],
        prm[12],
        prm[13],
        prm[14],
        velocity,
        codes[5],
    )


def step_arrays(shape, lo, dx, dom_lo, dom_hi, prm, vegf_kind, boundary, dt, decay, scale, order=2):
    """cell_step's packed inputs (geom, codes, prm) from the named ones; built once per run.

    ``shape``, ``lo``, ``dx``: the 3-D grid's (``cells.GridGeometry``); ``dom_lo``, ``dom_hi``:
    the domain's corners (d entries; padded to 3); ``prm``: the CELL_PARAM_ORDER values.
    """
    geom = np.zeros((4, 3))
    geom[0], geom[1] = np.asarray(lo, float)[:3], np.asarray(dx, float)[:3]
    d = len(dom_lo)
    geom[2, :d], geom[3, :d] = dom_lo, dom_hi
    codes = np.array([*np.asarray(shape, np.int64)[:3], vegf_kind, boundary, order], np.int64)
    step_prm = np.concatenate([np.asarray(prm, float), [dt, decay, scale]])
    if step_prm.size != len(STEP_PARAM_ORDER):
        raise ValueError(
            f"expected {len(CELL_PARAM_ORDER)} cell parameters ({', '.join(CELL_PARAM_ORDER)}), got {len(prm)}"
        )
    return geom, codes, step_prm
