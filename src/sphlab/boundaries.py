"""Boundary treatments.

* Virtual (dummy) particles on a lattice outside the fluid, either with fixed properties (the
  paper's virtual particles) or with the pressure the fluid needs (Adami, Hu & Adams 2012).
* Geometric walls: planes that reflect a particle crossing them in a time step, with a coefficient
  of restitution (the paper's collision walls).
* Repulsive boundary particles with the Lennard-Jones-like force of Liu & Liu (2003, eq. 4.93).
"""

from __future__ import annotations

import numpy as np

from ._jit import jit
from .vectors import dot, load, scale, store, sub

WALL_FIXED, WALL_ADAMI = 0, 1
WALL_MODELS = {"fixed": WALL_FIXED, "adami": WALL_ADAMI}


def wall_layers(x_min: float, x_max: float, y_min: float, y_top: float | None, dx: float,
                layers: int, *, top: bool = False) -> np.ndarray:
    """Lattice wall particles around the box [x_min, x_max] x [y_min, y_top]: ``layers`` rows
    below the floor and beside the side walls (and above the top when ``top``), spacing dx,
    the first layer dx/2 outside the box, aligned with a fluid lattice at (i + 1/2) dx."""
    nx = int(round((x_max - x_min) / dx))
    ny = int(round((y_top - y_min) / dx))
    pts = []
    for j in range(-layers, ny + (layers if top else 0)):
        for i in range(-layers, nx + layers):
            inside = 0 <= i < nx and 0 <= j < ny
            if inside:
                continue
            pts.append((x_min + (i + 0.5) * dx, y_min + (j + 0.5) * dx))
    return np.array(pts)


def basin_wall_layers(side: float, z_top: float, dx: float, layers: int) -> np.ndarray:
    """Lattice wall particles of an open square basin [0, side]^2 x [0, z_top] (3D): ``layers``
    layers below the floor and beside the four side walls, spacing dx, the first layer dx/2
    outside the basin, aligned with a fluid lattice at (i + 1/2) dx (:func:`wall_layers` in 3D)."""
    n, nz = int(round(side / dx)), int(round(z_top / dx))
    return open_box_wall_layers((n, n, nz), (dx, dx, dx), layers)


def open_box_wall_layers(cells, spacing, layers: int) -> np.ndarray:
    """Lattice wall particles around an open box of ``cells`` (nx, ny, nz) lattice cells of
    ``spacing`` (sx, sy, sz), its corner at the origin: ``layers`` layers below the floor and
    beside the four side walls, the first half a spacing outside the box."""
    nx, ny, nz = cells
    ii, jj, kk = np.meshgrid(np.arange(-layers, nx + layers), np.arange(-layers, ny + layers),
                             np.arange(-layers, nz), indexing="ij")
    inside = (ii >= 0) & (ii < nx) & (jj >= 0) & (jj < ny) & (kk >= 0)
    lattice = np.column_stack([ii[~inside], jj[~inside], kk[~inside]])
    return (lattice + 0.5) * np.asarray(spacing, dtype=np.float64)


def wall_line(p0, p1, spacing: float) -> np.ndarray:
    """Boundary particles on the segment p0-p1 (both ends included), about ``spacing`` apart."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    n = max(1, int(round(np.linalg.norm(p1 - p0) / spacing)))
    s = np.linspace(0.0, 1.0, n + 1)[:, None]
    return p0 + s * (p1 - p0)


@jit(inline=True)
def adami_wall_pressure(sum_pw, sum_rho_gr_w, sum_w):
    """Wall pressure of Adami, Hu & Adams (2012, eq. 27) for a wall at rest:

        p_w = (sum_f p_f W_wf + g . sum_f rho_f r_wf W_wf) / sum_f W_wf

    (the sums are over fluid neighbours f of the wall particle w; r_wf = x_w - x_f). Clamped at
    zero so that walls never pull on the fluid.
    """
    if sum_w <= 0.0:
        return 0.0
    return max((sum_pw + sum_rho_gr_w) / sum_w, 0.0)


@jit(inline=True)
def lennard_jones_ab(r, d, r0):
    """Magnitude factor of the repulsive boundary force of Liu & Liu (2003, eq. 4.93):

        f_ab = D [(r0/r)^12 - (r0/r)^4] r_ab / r^2   for r < r0, else 0

    (acceleration of the fluid particle a; returns the factor multiplying r_ab).
    """
    if r >= r0 or r <= 0.0:
        return 0.0
    q = r0 / r
    q4 = q * q * q * q
    return d * (q4 * q4 * q4 - q4) / (r * r)


@jit(inline=True)
def plane_distance(x_a, planes, k, dim):
    """Signed distance of the point ``x_a`` from collision plane ``k`` (a row of ``planes``: a
    point of the plane, then its inward unit normal; 2 dim numbers), and the normal."""
    normal = load(planes[:, dim:], k, dim)
    return dot(sub(x_a, load(planes, k, dim)), normal), normal


@jit()
def reflect_off_planes(x, v, kind, planes, restitution, dim=2):
    """Collision walls: a fluid particle behind a plane (point p, inward normal n) is put back by
    mirroring its penetration depth, scaled by the restitution coefficient e, and its normal
    velocity becomes -e v_n (the paper's geometric walls)."""
    for a in range(x.shape[0]):
        if kind[a] != 0:
            continue
        for k in range(planes.shape[0]):
            d, normal = plane_distance(load(x, a, dim), planes, k, dim)
            if d < 0.0:
                store(x, a, sub(load(x, a, dim), scale((1.0 + restitution) * d, normal)))
                v_a = load(v, a, dim)
                vn = dot(v_a, normal)
                if vn < 0.0:
                    store(v, a, sub(v_a, scale((1.0 + restitution) * vn, normal)))
