"""Neighbour search: the paper's "direct" all-pairs search and a cell-linked list ("grid").

Both are one data structure, in 2 or 3 dimensions: particles binned into square (cubic) cells,
numbered x fastest, then y, then z, with ``REACH`` layers of empty ghost cells around the grid, so
that the block of (2 REACH + 1)^dim cells around any particle's cell exists and needs no bounds
checks. The grid search uses cells at least 1/REACH of the support radius wide (REACH = 2: a
block of 5 x 5 (x 5) half-support cells holds fewer candidates than 3 x 3 (x 3) support-wide
cells, and is faster to scan); the direct search is the same structure with a single cell that
holds every particle, so the same loops serve both. The bins are built by a counting sort
(O(N)). Each row of the block is one contiguous range of ``order``.

Two particles are neighbours when ``|x_a - x_b| <= radius`` (the support radius), a != b.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from numba import literally

from ._jit import call_with_literals, forget_last_call, jit
from .vectors import dot, load, sub

SEARCH_METHODS = ("grid", "direct")

REACH = 2  # cells of the block on each side of a particle's cell
# Cells are made this much wider than radius / REACH so that rounding in the cell index of a
# particle on a cell edge can never separate two neighbours by more than REACH cells.
_CELL_MARGIN = 1.0 + 1e-9
_MAX_CELLS_PER_PARTICLE = 16


@dataclass
class CellGrid:
    """A cell grid over a fixed box of 2 or 3 axes. ``nx``, ``ny``, ``nz`` include the REACH
    ghost layers (``nz`` = 1 for a 2D box)."""

    origin: np.ndarray  # lower-left corner of the first real cell (m)
    cell_size: float
    nx: int
    ny: int
    cell_start: np.ndarray  # (nx*ny*nz + 1,) start of each cell's run in ``order``
    order: np.ndarray  # particle indices sorted by cell
    cell_of: np.ndarray  # cell index of each particle
    nz: int = 1

    @classmethod
    def for_box(cls, lower, upper, radius: float, n: int, method: str = "grid", bins: bool = True,
                spare_cells: int = 1024) -> "CellGrid":
        """Grid over the box [lower, upper] for support ``radius`` and ``n`` particles.
        ``bins`` False: the geometry only (origin, cell size, counts), no bin arrays (for a
        scheme that sorts the particles into cells itself). The cells are 1/REACH of the support
        wide unless that makes more than ``spare_cells`` + 16 per particle (then wider)."""
        if method not in SEARCH_METHODS:
            raise ValueError(f"unknown neighbour search {method!r}; accepted: {', '.join(SEARCH_METHODS)}")
        if not radius > 0.0:
            raise ValueError(f"neighbour search radius must be > 0, got {radius!r}")
        lower = np.asarray(lower, dtype=np.float64)
        upper = np.asarray(upper, dtype=np.float64)
        span = float(np.max(upper - lower))
        dim = len(lower)
        if dim not in (2, 3):
            raise ValueError(f"a cell grid has 2 or 3 axes, got {dim}")
        if method == "direct":
            cell_size = max(span, radius) * 2.0 + 1.0
            counts = [1] * dim
        else:
            cell_size = radius / REACH * _CELL_MARGIN
            # at most ~_MAX_CELLS_PER_PARTICLE cells per particle: a few far-apart particles would
            # otherwise ask for an enormous grid of empty cells; wider cells stay correct (they
            # only hold more candidates)
            cells = _MAX_CELLS_PER_PARTICLE * n + spare_cells
            side = math.sqrt(cells) if dim == 2 else math.cbrt(cells)
            cell_size = max(cell_size, span / (side - 1.0))
            counts = [max(1, int(np.ceil((upper[d] - lower[d]) / cell_size)) + 1) for d in range(dim)]
        nx, ny, nz = (c + 2 * REACH for c in counts + [1 - 2 * REACH] * (3 - dim))
        ncell, nb = (nx * ny * nz, n) if bins else (0, 0)
        return cls(
            origin=lower.copy(), cell_size=float(cell_size), nx=nx, ny=ny,
            cell_start=np.zeros(ncell + 1, dtype=np.int64),
            order=np.zeros(nb, dtype=np.int64), cell_of=np.zeros(nb, dtype=np.int64), nz=nz,
        )

    def build(self, x: np.ndarray) -> None:
        """Bin the particles at positions ``x`` (counting sort)."""
        bin_particles(x, self.origin, self.cell_size, self.nx, self.ny, self.nz, self.cell_of, self.cell_start,
                      self.order, x.shape[1])


@jit(inline=True)
def axis_cell(x_d, origin_d, cell_size, n_d):
    """Cell number along one axis (of ``n_d`` cells, ghost layers included) of the coordinate
    ``x_d``, clamped into the real cells (a point outside the grid's box goes to its edge
    cell), for a grid of 2 or 3 axes."""
    i = int(np.floor((x_d - origin_d) / cell_size)) + REACH
    return min(max(i, REACH), n_d - 1 - REACH)


@jit(inline=True)
def block_rows(dim):
    """Rows of cells in the block around a cell: (2 REACH + 1)^(dim - 1), each a contiguous run
    of cells along x (cells numbered x fastest, then y, then z)."""
    return (2 * REACH + 1) ** (dim - 1)


@jit(inline=True)
def block_row_of(cell_start, cell, row, nx, nxy, dim):
    """Index range ``[lo, hi)`` (in cell order) of row ``row`` (0 .. :func:`block_rows` - 1) of
    the block of (2 REACH + 1)^dim cells around ``cell``, in a grid of ``nx`` cells along x and
    ``nxy`` in a layer of constant z: rows by increasing y, then z, so that the block is walked
    in memory order (in 2D, row r is the row of cells ``dj = r - REACH`` away along y)."""
    dj = row % (2 * REACH + 1) - REACH
    dk = row // (2 * REACH + 1) - REACH * (dim - 2)
    start = cell + dj * nx + dk * nxy
    return cell_start[start - REACH], cell_start[start + REACH + 1]


@jit()
def counting_sort(cell_of, n, n_cells, cell_start, fill, order):
    """Counting sort of the ``n`` particles by their cells ``cell_of`` (0 .. ``n_cells`` - 1), stable:
    ``order[cell_start[c]:cell_start[c + 1]]`` are the particles of cell c, in the order they
    come in. ``fill`` is work space of ``n_cells`` entries. (The one counting sort: the weakly
    compressible scheme's :func:`~sphlab.schemes.wcsph.sort.sort_by_cell` numbers the cells of
    its fluid window and sorts with it.)"""
    cell_start[:n_cells + 1] = 0
    for a in range(n):
        cell_start[cell_of[a] + 1] += 1
    for c in range(n_cells):
        cell_start[c + 1] += cell_start[c]
        fill[c] = cell_start[c]
    for a in range(n):
        c = cell_of[a]
        order[fill[c]] = a
        fill[c] += 1


@jit()
def bin_particles(x, origin, cell_size, nx, ny, nz, cell_of, cell_start, order, dim):
    """The particles at ``x`` into the cells of the grid (:func:`axis_cell` per axis, cells numbered
    x fastest, then y, then z), by :func:`counting_sort`."""
    n = x.shape[0]
    for a in range(n):
        c = axis_cell(x[a, 0], origin[0], cell_size, nx) + nx * axis_cell(x[a, 1], origin[1], cell_size, ny)
        if dim == 3:
            c += nx * ny * axis_cell(x[a, 2], origin[2], cell_size, nz)
        cell_of[a] = c
    counting_sort(cell_of, n, nx * ny * nz, cell_start, np.empty(nx * ny * nz, np.int64), order)


@jit(inline=True)
def _neighbours_of(x, a, r2max, cell_of, cell_start, order, nx, nxy, index, k0, write, dim):
    """The neighbours of particle ``a`` (within ``sqrt(r2max)``, not itself) in the order of the
    block walk; returns their count and, with ``write``, writes them to ``index[k0:]``. Counting
    and writing are the same code, so that counts and lists agree."""
    k = 0
    x_a = load(x, a, dim)
    for row in range(block_rows(dim)):
        lo, hi = block_row_of(cell_start, cell_of[a], row, nx, nxy, dim)
        for s in range(lo, hi):
            b = order[s]
            r_ab = sub(x_a, load(x, b, dim))
            if b != a and dot(r_ab, r_ab) <= r2max:
                if write:
                    index[k0 + k] = b
                k += 1
    return k


@jit()
def _neighbour_lists(x, radius, cell_of, cell_start, order, nx, nxy, start, index, write, dim):
    """The lengths of the neighbour lists into ``start[1:]`` (``write`` False), or the lists
    into ``index`` at ``start`` (``write`` True)."""
    literally(dim)
    r2max = radius * radius
    for a in range(x.shape[0]):
        k = _neighbours_of(x, a, r2max, cell_of, cell_start, order, nx, nxy, index, start[a], write, dim)
        if write:
            # a fixed order (ascending particle index) makes every sum over neighbours reproducible
            index[start[a]:start[a] + k].sort()
        else:
            start[a + 1] = k


def neighbour_lists(x: np.ndarray, radius: float, method: str = "grid"):
    """CSR neighbour lists ``(start, index)`` of the particles at ``x`` (N, 2 or 3): the neighbours
    of a are ``index[start[a]:start[a+1]]``, in ascending order. Used for static particles, the
    benchmarks' pair counts and the tests."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    dim = x.shape[1] if x.ndim == 2 and x.shape[1] in (2, 3) else 2
    lower = x.min(axis=0) if len(x) else np.zeros(dim)
    upper = x.max(axis=0) if len(x) else np.zeros(dim)
    grid = CellGrid.for_box(lower, upper, radius, len(x), method)
    grid.build(x)
    start = np.zeros(len(x) + 1, dtype=np.int64)
    nxy = grid.nx * grid.ny
    call_with_literals(_neighbour_lists, (10,), x, radius, grid.cell_of, grid.cell_start, grid.order, grid.nx, nxy,
                       start, start, False, dim)
    np.cumsum(start[1:], out=start[1:])
    index = np.zeros(start[-1], dtype=np.int64)
    call_with_literals(_neighbour_lists, (10,), x, radius, grid.cell_of, grid.cell_start, grid.order, grid.nx, nxy,
                       start, index, True, dim)
    forget_last_call(_neighbour_lists)  # (its arrays, the lists among them, are not held after the call)
    return start, index
