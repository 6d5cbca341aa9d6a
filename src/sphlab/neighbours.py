"""Neighbour search: the paper's "direct" all-pairs search and a cell-linked list ("grid").

Both are one data structure: particles binned into square cells, with the cell numbering
row-major and ``REACH`` layers of empty ghost cells around the grid, so that the block of
(2 REACH + 1)^2 cells around any particle's cell exists and needs no bounds checks. The grid search
uses cells at least 1/REACH of the support radius wide (REACH = 2: a 5 x 5 block of half-support
cells, 40 candidates per particle on a square lattice at a 2.6 dx support instead of 59 in a
3 x 3 block of support-wide cells, and twice as fast to scan); the direct search is the same
structure with a single cell that holds every particle, so the same gather loops serve both. The
bins are rebuilt by a counting sort (O(N)). Each row of the block is one contiguous range of
``order`` because cells are numbered row-major.

Two particles are neighbours when ``|x_a - x_b| <= radius`` (the support radius), a != b.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._jit import jit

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
    cell_start: np.ndarray  # (nx*ny + 1,) start of each cell's run in ``order``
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
        if dim not in (2, 3) or (bins and dim != 2):
            raise ValueError(f"a cell grid has 2 or 3 axes (bins: 2), got {dim}")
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
        ncell, nb = (nx * ny, n) if bins else (0, 0)
        return cls(
            origin=lower.copy(), cell_size=float(cell_size), nx=nx, ny=ny,
            cell_start=np.zeros(ncell + 1, dtype=np.int64),
            order=np.zeros(nb, dtype=np.int64), cell_of=np.zeros(nb, dtype=np.int64), nz=nz,
        )

    def build(self, x: np.ndarray) -> None:
        """Bin the particles at positions ``x`` (counting sort)."""
        bin_particles(x, self.origin, self.cell_size, self.nx, self.ny,
                      self.cell_of, self.cell_start, self.order)


@jit(inline=True)
def cell_coords(x0, x1, origin, cell_size, nx, ny):
    """Column and row (i, j) of the cell of the point (x0, x1), clamped into the real cells."""
    i = int(np.floor((x0 - origin[0]) / cell_size)) + REACH
    j = int(np.floor((x1 - origin[1]) / cell_size)) + REACH
    return min(max(i, REACH), nx - 1 - REACH), min(max(j, REACH), ny - 1 - REACH)


@jit(inline=True)
def cell_index(x0, x1, origin, cell_size, nx, ny):
    """Row-major cell number of the point (x0, x1), clamped into the real cells."""
    i, j = cell_coords(x0, x1, origin, cell_size, nx, ny)
    return j * nx + i


@jit(inline=True)
def block_row(cell_start, cell, nx, dj):
    """Index range ``[lo, hi)`` (in cell order) of row ``dj`` (-REACH..REACH) of the block of
    (2 REACH + 1)^2 cells around ``cell``: every loop over neighbour candidates walks the block
    with this, row by row, ``for dj in range(-REACH, REACH + 1)``."""
    row = cell + dj * nx
    return cell_start[row - REACH], cell_start[row + REACH + 1]


@jit(inline=True)
def axis_cell(x_d, origin_d, cell_size, n_d):
    """Cell number along one axis (of ``n_d`` cells, ghost layers included) of the coordinate
    ``x_d``, clamped into the real cells: the per-axis rule of :func:`cell_coords`, for a grid
    of 2 or 3 axes."""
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
    in memory order. In 2D, row r is :func:`block_row`'s ``dj = r - REACH``."""
    dj = row % (2 * REACH + 1) - REACH
    dk = row // (2 * REACH + 1) - REACH * (dim - 2)
    start = cell + dj * nx + dk * nxy
    return cell_start[start - REACH], cell_start[start + REACH + 1]


@jit()
def bin_particles(x, origin, cell_size, nx, ny, cell_of, cell_start, order):
    """Counting sort of particles into cells: ``order[cell_start[c]:cell_start[c+1]]`` is cell c."""
    n = x.shape[0]
    ncell = nx * ny
    cell_start[:] = 0
    for a in range(n):
        c = cell_index(x[a, 0], x[a, 1], origin, cell_size, nx, ny)
        cell_of[a] = c
        cell_start[c + 1] += 1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:-1].copy()
    for a in range(n):
        c = cell_of[a]
        order[fill[c]] = a
        fill[c] += 1


@jit()
def _count_neighbours(x, radius, origin, cell_size, nx, cell_of, cell_start, order, counts):
    r2max = radius * radius
    for a in range(x.shape[0]):
        ca = cell_of[a]
        k = 0
        for dj in range(-REACH, REACH + 1):
            lo, hi = block_row(cell_start, ca, nx, dj)
            for s in range(lo, hi):
                b = order[s]
                d0 = x[a, 0] - x[b, 0]
                d1 = x[a, 1] - x[b, 1]
                if b != a and d0 * d0 + d1 * d1 <= r2max:
                    k += 1
        counts[a] = k


@jit()
def _fill_neighbours(x, radius, origin, cell_size, nx, cell_of, cell_start, order, start, index):
    r2max = radius * radius
    for a in range(x.shape[0]):
        ca = cell_of[a]
        k = start[a]
        for dj in range(-REACH, REACH + 1):
            lo, hi = block_row(cell_start, ca, nx, dj)
            for s in range(lo, hi):
                b = order[s]
                d0 = x[a, 0] - x[b, 0]
                d1 = x[a, 1] - x[b, 1]
                if b != a and d0 * d0 + d1 * d1 <= r2max:
                    index[k] = b
                    k += 1
        # a fixed order (ascending particle index) makes every sum over neighbours reproducible
        index[start[a]:k].sort()


def neighbour_lists(x: np.ndarray, radius: float, method: str = "grid"):
    """CSR neighbour lists ``(start, index)``: the neighbours of a are ``index[start[a]:start[a+1]]``,
    in ascending order. Used for static particles and by the tests."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    lower = x.min(axis=0) if len(x) else np.zeros(2)
    upper = x.max(axis=0) if len(x) else np.zeros(2)
    grid = CellGrid.for_box(lower, upper, radius, len(x), method)
    grid.build(x)
    counts = np.zeros(len(x), dtype=np.int64)
    _count_neighbours(x, radius, grid.origin, grid.cell_size, grid.nx, grid.cell_of,
                      grid.cell_start, grid.order, counts)
    start = np.zeros(len(x) + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    index = np.zeros(start[-1], dtype=np.int64)
    _fill_neighbours(x, radius, grid.origin, grid.cell_size, grid.nx, grid.cell_of,
                     grid.cell_start, grid.order, start, index)
    return start, index
