"""Alternative depositions of H = sum_i exp(-|x - x_i|/a5) on a coarse grid (issue 9 study; NOT wired into the package).

``point`` (the default everywhere, ``kernel_h.update_h``) samples the kernel at the
nodes. On a grid with dx ~ 2 a5 the nodal sum of one cell's kernel, times the cell
volume, is between 0.93 and 1.25 times the continuous integral 2 pi a5^2 (2-D),
depending on where the cell sits between nodes.

``mass`` keeps the nodal shape but scales each cell's contribution so that its discrete
integral equals the continuous integral of the kernel over the domain (walls cut the
kernel: the part beyond each wall, 2 a5^2 G(s/a5) in 2-D with G(z) = int_z^inf u K1(u) du,
is subtracted; in 1-D and 3-D the same is done with the matching formula, see
``_kernel_mass``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True, fastmath=True)

# G(z) = int_z^inf u K1(u) du on z in [0, 40], for the 2-D wall correction
_GZ = np.linspace(0.0, 40.0, 4001)


def _g_table():
    from scipy.integrate import quad
    from scipy.special import k1

    vals = np.empty_like(_GZ)
    tail = 0.0
    vals[-1] = 0.0
    for m in range(len(_GZ) - 2, -1, -1):
        a, b = _GZ[m], _GZ[m + 1]
        tail += quad(lambda u: u * k1(u) if u > 0 else 1.0, a, b)[0]
        vals[m] = tail
    return vals


_GV = _g_table()


@_jit
def _g_interp(z, gz, gv):
    if z >= gz[-1]:
        return 0.0
    s = z / (gz[1] - gz[0])
    m = int(s)
    t = s - m
    return gv[m] * (1 - t) + gv[m + 1] * t


@_jit
def _kernel_mass(centre, d, a5, dom_lo, dom_hi, gz, gv):
    """Continuous integral of exp(-|x - c|/a5) over the domain box (walls one at a time)."""
    if d == 1:
        total = 2.0 * a5
        for a in range(1):
            total -= a5 * np.exp(-(centre[a] - dom_lo[a]) / a5)
            total -= a5 * np.exp(-(dom_hi[a] - centre[a]) / a5)
        return total
    if d == 2:
        total = 2.0 * np.pi * a5 * a5
        for a in range(2):
            total -= 2.0 * a5 * a5 * _g_interp((centre[a] - dom_lo[a]) / a5, gz, gv)
            total -= 2.0 * a5 * a5 * _g_interp((dom_hi[a] - centre[a]) / a5, gz, gv)
        return total
    # 3-D: beyond a plane at distance s = z a5: 2 pi a5^3 (2 + z) exp(-z)
    total = 8.0 * np.pi * a5**3
    for a in range(3):
        for s in (centre[a] - dom_lo[a], dom_hi[a] - centre[a]):
            z = s / a5
            total -= 2.0 * np.pi * a5**3 * (2.0 + z) * np.exp(-z)
    return total


@_jit
def update_h_mass(cells, lo, dx, shape, a5, radius, h, n_old, support, coords, stamp, mark, dom_lo, dom_hi, gz, gv):
    """As ``kernel_h.update_h``, each cell's kernel scaled to its continuous integral."""
    n1, n2 = shape[1], shape[2]
    for m in range(n_old):
        h[coords[m, 0], coords[m, 1], coords[m, 2]] = 0.0
    d = cells.shape[1]
    vol = 1.0
    for a in range(d):
        vol *= dx[a]
    count = 0
    r2max = radius * radius
    inv_a5 = 1.0 / a5
    lo_idx = np.zeros(3, np.int64)
    hi_idx = np.zeros(3, np.int64)
    centre = np.zeros(3)
    for c in range(cells.shape[0]):
        for a in range(3):
            if a < d:
                centre[a] = cells[c, a]
                lo_idx[a] = max(0, int(np.floor((centre[a] - radius - lo[a]) / dx[a] - 0.5)))
                hi_idx[a] = min(shape[a] - 1, int(np.ceil((centre[a] + radius - lo[a]) / dx[a] - 0.5)))
            else:
                lo_idx[a] = 0
                hi_idx[a] = 0
        for sweep in range(2):
            if sweep == 0:
                nodal = 0.0
            else:
                scale = _kernel_mass(centre, d, a5, dom_lo, dom_hi, gz, gv) / (nodal * vol)
            for i in range(lo_idx[0], hi_idx[0] + 1):
                dxi = lo[0] + (i + 0.5) * dx[0] - centre[0]
                for j in range(lo_idx[1], hi_idx[1] + 1):
                    dyj = (lo[1] + (j + 0.5) * dx[1] - centre[1]) if d > 1 else 0.0
                    for k in range(lo_idx[2], hi_idx[2] + 1):
                        dzk = (lo[2] + (k + 0.5) * dx[2] - centre[2]) if d > 2 else 0.0
                        r2 = dxi * dxi + dyj * dyj + dzk * dzk
                        if r2 >= r2max:
                            continue
                        e = np.exp(-np.sqrt(r2) * inv_a5)
                        if sweep == 0:
                            nodal += e
                            continue
                        p = (i * n1 + j) * n2 + k
                        if stamp[p] != mark:
                            stamp[p] = mark
                            h[i, j, k] = 0.0
                            support[count] = p
                            coords[count, 0], coords[count, 1], coords[count, 2] = i, j, k
                            count += 1
                        h[i, j, k] += scale * e
    return count


DEPOSITIONS = ("point", "mass")


def make_update_h(kind: str, dom_lo, dom_hi):
    """A callable with ``kernel_h.update_h``'s signature for deposition ``kind``."""
    from angio_sweep.model.kernel_h import update_h

    if kind == "point":
        return update_h
    if kind == "mass":
        lo_, hi_ = np.asarray(dom_lo, float), np.asarray(dom_hi, float)

        def update(cells, lo, dx, shape, a5, radius, h, n_old, support, coords, stamp, mark):
            return update_h_mass(
                cells, lo, dx, shape, a5, radius, h, n_old, support, coords, stamp, mark, lo_, hi_, _GZ, _GV
            )

        return update
    raise ValueError(f"unknown deposition {kind!r}; expected one of {DEPOSITIONS}")


def mass_ratio(x, a5, lo, dx, shape, domain) -> float:
    """Nodal kernel mass / continuous mass for one cell at ``x`` (diagnostic)."""
    d = len(x)
    nodes = [lo[a] + (np.arange(shape[a]) + 0.5) * dx[a] for a in range(d)]
    grids = np.meshgrid(*nodes, indexing="ij")
    r = np.sqrt(sum((g - x[a]) ** 2 for a, g in enumerate(grids)))
    nodal = np.exp(-r / a5).sum() * math.prod(dx[:d])
    c = np.zeros(3)
    c[:d] = x
    return nodal / _kernel_mass(c, d, a5, np.asarray(domain)[:, 0], np.asarray(domain)[:, 1], _GZ, _GV)


if __name__ == "__main__":  # self-check: an interior cell's scaled kernel integrates to 2 pi a5^2
    from angio_sweep.model.cells import GridGeometry

    dom = [[0.0, 50.0], [-25.0, 25.0]]
    g = GridGeometry.from_bounds(dom, [256, 256])
    for x in ([25.0, 0.0], [25.0977, 0.0977], [0.05, 3.0]):
        cells = np.array([x])
        h = np.zeros(tuple(g.shape))
        n = g.size
        sup, co, st = np.zeros(n, np.int64), np.zeros((n, 3), np.int64), np.zeros(n, np.int64)
        upd = make_update_h("mass", np.array(dom)[:, 0], np.array(dom)[:, 1])
        upd(cells, g.lo, g.dx, g.shape, 0.1, 3.0, h, 0, sup, co, st, 1)
        c = np.zeros(3)
        c[:2] = x
        exact = _kernel_mass(c, 2, 0.1, np.array(dom)[:, 0], np.array(dom)[:, 1], _GZ, _GV)
        print(
            x,
            "nodal/continuous before:",
            round(mass_ratio(np.array(x), 0.1, g.lo, g.dx, (256, 256), dom), 4),
            "after:",
            h.sum() * g.cell_volume / exact,
        )
