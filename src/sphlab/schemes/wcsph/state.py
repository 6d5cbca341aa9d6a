"""The arrays of the weakly compressible scheme: the particles in cell order inside a compiled
call (:class:`SortedState`), the work arrays of one evaluation (:class:`Work`), and the
particles' own arrays as the compiled calls take them (:class:`ParticleArrays`).

Vectors (positions, velocities, accelerations) are (N, dim) arrays, dim 2 or 3.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .params import NEAR_WIDTH


class SortedState(NamedTuple):
    """The particles inside a compiled call, physically ordered by (cell, index): the loops read
    neighbours as contiguous runs of memory. ``index`` is each particle's row in the
    :class:`~sphlab.particles.Particles` arrays (which stay in that order outside the calls);
    ``cell`` its cell. ``x_start .. e_start`` hold the state at the start of a step (two-stage
    updates); ``acc, drho, de`` the latest rates."""

    x: np.ndarray
    v: np.ndarray
    rho: np.ndarray
    e: np.ndarray
    p: np.ndarray
    m: np.ndarray
    x_start: np.ndarray
    v_start: np.ndarray
    rho_start: np.ndarray
    e_start: np.ndarray
    acc: np.ndarray
    drho: np.ndarray
    de: np.ndarray
    kind: np.ndarray
    index: np.ndarray
    free_surface: np.ndarray
    cell: np.ndarray


def sorted_state(n: int, dim: int = 2) -> SortedState:
    def f(*shape):
        return np.zeros(shape)
    return SortedState(f(n, dim), f(n, dim), f(n), f(n), f(n), f(n), f(n, dim), f(n, dim), f(n), f(n),
                       f(n, dim), f(n), f(n), np.zeros(n, np.int8), np.zeros(n, np.int64),
                       np.zeros(n, np.int8), np.zeros(n, np.int64))


class Work(NamedTuple):
    """Work arrays of one evaluation, in cell order (``cell_of`` in the order before the sort)."""

    cell_of: np.ndarray  # cell of each particle, before the sort
    cell_start: np.ndarray  # (ncell + 2,) start of each cell's run (the cells of the fluid's window)
    fluid_start: np.ndarray  # (ncell + 2,) running count of fluid particles per cell
    fill: np.ndarray  # (ncell + 1,) counting-sort cursor
    perm: np.ndarray  # sorted position -> position before the sort
    fluid_list: np.ndarray  # positions of the fluid particles
    wall_list: np.ndarray  # positions of the dummy particles with fluid in their block (Adami)
    p_rho2: np.ndarray  # p / rho^2
    volume: np.ndarray  # m / rho
    div_r: np.ndarray  # free-surface indicator (fluid)
    shepard: np.ndarray  # sum_b V_b W_ab (fluid)
    rho_cspm: np.ndarray  # CSPM density (fluid)
    cspm_inv: np.ndarray  # (n, dim^2) inverse CSPM moment matrix, row-major (fluid)
    identity: np.ndarray  # 0, 1, ..., n - 1: the particles' own order
    near: np.ndarray  # (threads, width) neighbour lists of the pair loops, one row per thread; unsigned,
    # so that the loads through them need no negative-index wraparound
    near_r2: np.ndarray  # (threads, width) the squared distances of a pair list (:func:`~.pairs.listed_in_support`)
    most_in_cell: np.ndarray  # (1,) the most particles in one cell (bounds a block's candidates)
    grid_cell: np.ndarray  # (n, dim) the cell of each particle along each axis of the whole grid, before the sort
    x_build: np.ndarray  # (n, dim) positions (in cell order) at which the pair lists were built
    pair_start: np.ndarray  # (n,) fluid particle i's pairs are pairs[pair_start[i]:pair_end[i]], then wall
    # particle j's (wall_list[j]) at n_fluid + j
    pair_end: np.ndarray  # (n,) the end of each list (its start plus its length)
    list_room: np.ndarray  # (2,) the room of a fluid particle's list and of a wall particle's in pairs
    kept: np.ndarray  # (5,) 1 if the latest time loop's sorted state and lists are still those of these arrays
    # (no sort since), then its list lengths and window strides: n_fluid, n_wall, nx, nxy (:func:`~.pairs.kept_state`)


def work_arrays(n: int, ncell: int, dim: int = 2) -> Work:
    """The work arrays; the per-cell ones in 4 bytes (a grid can have up to ~16 cells per particle),
    with room for the window's cells and its last cell (:func:`~.sort.sort_by_cell`)."""
    per_cell = np.int32 if n < 2**31 - 1 else np.int64
    return Work(np.zeros(n, np.int64), np.zeros(ncell + 2, per_cell), np.zeros(ncell + 2, per_cell),
                np.zeros(ncell + 1, per_cell), np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n, np.int64),
                np.zeros(n), np.zeros(n), np.zeros(n), np.ones(n), np.zeros(n), np.zeros((n, dim * dim)),
                np.arange(n, dtype=np.int64), np.zeros((numba.config.NUMBA_NUM_THREADS, NEAR_WIDTH), np.uint64),
                np.zeros((numba.config.NUMBA_NUM_THREADS, NEAR_WIDTH)),
                np.zeros(1, np.int64), np.zeros((n, dim), np.int32), np.zeros((n, dim)), np.zeros(n, np.int64),
                np.zeros(n, np.int64), np.zeros(2, np.int64), np.zeros(5, np.int64))


class ParticleArrays(NamedTuple):
    """The particles' own arrays (in their own order, the index order) and the rates of the latest
    evaluation, as the compiled calls take them."""

    x: np.ndarray
    v: np.ndarray
    rho: np.ndarray
    p: np.ndarray
    m: np.ndarray
    e: np.ndarray
    kind: np.ndarray
    free_surface: np.ndarray
    acc: np.ndarray
    drho: np.ndarray
    de: np.ndarray
    div_r: np.ndarray
