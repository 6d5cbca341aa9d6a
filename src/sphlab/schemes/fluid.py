"""Weakly compressible SPH: continuity, momentum, energy and the Tait equation of state.

Inside a compiled call the particles live in a :class:`SortedState`, physically ordered by cell
(the stable (cell, particle index) order of a counting sort), so that the neighbour candidates of a
particle are a few contiguous runs of memory. Each fluid particle has a pair list: the particles
within the support and a skin (:data:`NEIGHBOUR_SKIN`), built with the sort and kept, with the
order, until some fluid particle has moved half the skin (Verlet 1967). Outside the calls the
particles stay in their own order: snapshots, probes and checkpoints never see the sort, and a
call (a resumed run's first one too) starts from the lists and order of the latest build, so the
sums run over the same pairs in the same order however the steps are split.

One rate evaluation is three steps, its loops in gather form (each particle sums over its
neighbours and writes only its own values):

1. where the lists no longer hold, the sort and new lists; the equation of state of the fluid
   (paper eq. 19);
2. the wall pressure of the dummy particles that have fluid near (Adami et al. 2012), and where
   CSPM or the free surface need them the fluid sums: the free-surface indicator, the CSPM
   moments (Chen et al. 1999);
3. the rates pass: continuity (eq. 3) with optional density diffusion, momentum (eq. 4) with the
   pressure term, Monaghan's artificial viscosity (eq. 8), laminar viscosity (Morris 1997),
   gravity and repulsive wall forces, and the energy equation (eq. 5). The optional terms a case
   does not use are compiled out (:func:`terms_of`).

The time integrators (:mod:`sphlab.integrators`, driven by :func:`advance_fluid`) call that
evaluation once (Euler, symplectic Euler, the predictor-corrector) or twice (symplectic) per step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numba
import numpy as np
from numba import literally

from .._jit import ThreadChooser, call_with_literals, jit, prange, threads_for
from ..boundaries import WALL_ADAMI, WALL_MODELS, adami_wall_pressure, lennard_jones_ab, reflect_off_planes
from ..integrators import INTEGRATORS, drift_kick, stable_step, symplectic_corrector  # noqa: F401
from ..kernels import Kernel, kernel_dwdr, kernel_w
from ..neighbours import REACH, CellGrid, block_row, cell_coords
from ..particles import FLUID, VIRTUAL, WALL, Particles
from ..physics.continuity import continuity_ab, density_diffusion_ab
from ..physics.correction import cspm_moment_ab, invert_2x2
from ..physics.energy import energy_rate_ab, inv_r2_eta2
from ..physics.eos import pressure_from_modified, tait_density, tait_pressure
from ..physics.models import FluidModel
from ..physics.free_surface import div_r_ab
from ..physics.momentum import cspm_pressure_acceleration, momentum_ab
from ..physics.viscosity import monaghan_pi_ab, morris_viscosity_ab
from .base import Scheme

DENSITY_DIFFUSION = {"none": 0, "molteni_colagrossi": 1, "fourtakas": 2}


@jit(inline=True)
def neighbours_in_support(x, a, kind, cell, cell_start, nx, support2, only_kind, skip_kind, with_self, near):
    """The neighbours of particle ``a`` (positions in cell order) within the support, in the
    order of the block walk, written to ``near`` (wide enough for every candidate of the block,
    see :func:`near_buffer`); returns their count. Only particles of kind ``only_kind`` (-1:
    any) and not of kind ``skip_kind`` (-1: none); the particle itself (and any particle at its
    very position) only ``with_self``.

    The first half of the wall, fluid-moment and Lennard-Jones loops: the candidates of the block
    of cells are filtered here with no branch that depends on the candidate, so that the second
    half, the arithmetic, runs over the neighbours alone and vectorises
    (:data:`sphlab._jit.VECTORISE`). (The rates pass sums over the pair lists instead.)"""
    count = 0
    xa0 = x[a, 0]
    xa1 = x[a, 1]
    by_kind = only_kind >= 0 or skip_kind >= 0  # (a constant where the passes call this)
    for dj in range(-REACH, REACH + 1):
        lo, hi = block_row(cell_start, cell[a], nx, dj)
        # the candidates by an unsigned index: Numba then emits no negative-index wraparound per
        # load (as it must for a signed one), and no array view per row (as slices cost); the
        # particle kinds are read only where a kind is asked for. The filter alone on the 1e5
        # block, one thread: 10.1 ms (row slices, kinds read) -> 9.3 (unsigned) -> 7.5 (no kind read)
        for b in range(np.uint64(lo), np.uint64(hi)):
            rx = xa0 - x[b, 0]
            ry = xa1 - x[b, 1]
            r2 = rx * rx + ry * ry
            keep = (r2 < support2) & ((r2 != 0.0) | with_self)
            if by_kind:
                keep = keep & ((only_kind < 0) | (kind[b] == only_kind)) & (kind[b] != skip_kind)
            near[count] = b
            count += 1 if keep else 0
    return count


@jit(inline=True)
def near_buffer(near, most_in_cell, n):
    """One row per thread for :func:`neighbours_in_support` (row ``numba.get_thread_id()``),
    each wide enough for every candidate of a block of cells (at most (2 REACH + 1)^2 times the
    fullest cell, at most the ``n`` particles): ``near`` (the work array, reused call after
    call: no allocation per particle) when it is, else a wider one for this call."""
    need = min((2 * REACH + 1) * (2 * REACH + 1) * most_in_cell[0], n)
    if need <= near.shape[1]:
        return near
    return np.empty((near.shape[0], need), np.uint64)


@jit(inline=True)
def list_pairs(x, a, kind, cell, cell_start, nx, r2_list, skip_kind, pairs, k0, k1, write):
    """The pair list of particle ``a``: the particles within ``sqrt(r2_list)`` of it (not itself,
    not of kind ``skip_kind``; -1: none), in the order of the block walk; returns their count and,
    with ``write``, writes them to ``pairs[k0:k1]`` (never beyond ``k1``). Counting and writing
    are the same code, so that the counts and the lists agree to the last pair."""
    count = 0
    xa0 = x[a, 0]
    xa1 = x[a, 1]
    self_b = np.uint64(a)
    for dj in range(-REACH, REACH + 1):
        lo, hi = block_row(cell_start, cell[a], nx, dj)
        for b in range(np.uint64(lo), np.uint64(hi)):
            rx = xa0 - x[b, 0]
            ry = xa1 - x[b, 1]
            keep = (rx * rx + ry * ry < r2_list) & (b != self_b)
            if skip_kind >= 0:
                keep = keep & (kind[b] != skip_kind)
            if write and keep and k0 + count < k1:
                pairs[k0 + count] = b
            count += 1 if keep else 0
    return count


@jit(parallel=True)
def count_pairs(x, kind, cell, cell_start, nx, r2_list, skip_kind, fluid_list, n_fluid, pair_start, pairs):
    """The length of each fluid particle's pair list, in ``pair_start[1:]``."""
    for i in prange(n_fluid):
        pair_start[i + 1] = list_pairs(x, fluid_list[i], kind, cell, cell_start, nx, r2_list, skip_kind, pairs,
                                       0, 0, False)


@jit(parallel=True)
def fill_pairs(x, kind, cell, cell_start, nx, r2_list, skip_kind, fluid_list, n_fluid, pair_start, pairs):
    """Each fluid particle's pair list, at its place ``pairs[pair_start[i]:pair_start[i + 1]]``."""
    for i in prange(n_fluid):
        list_pairs(x, fluid_list[i], kind, cell, cell_start, nx, r2_list, skip_kind, pairs, pair_start[i],
                   pair_start[i + 1], True)


@jit()
def build_pairs(x, kind, cell, cell_start, nx, prm, skip_kind, fluid_list, n_fluid, pair_start, pairs):
    """The pair lists of the fluid particles of the sorted state (positions ``x``): every particle
    within (1 + skin) support radii (:data:`NEIGHBOUR_SKIN`). Returns ``pairs``, or a longer
    array where it is too short for them."""
    radius = prm.support_radius * (1.0 + prm.skin)
    r2_list = radius * radius
    count_pairs(x, kind, cell, cell_start, nx, r2_list, skip_kind, fluid_list, n_fluid, pair_start, pairs)
    pair_start[0] = 0
    for i in range(n_fluid):
        pair_start[i + 1] += pair_start[i]
    need = pair_start[n_fluid]
    if need > pairs.shape[0]:
        pairs = np.empty(need + need // 8, pairs.dtype)
    fill_pairs(x, kind, cell, cell_start, nx, r2_list, skip_kind, fluid_list, n_fluid, pair_start, pairs)
    return pairs


@jit()
def moved_past_skin(x, x_build, fluid_list, n_fluid, prm):
    """True once some fluid particle is more than half the skin away from where the pair lists
    were built: a pair within the support may then be missing from them (with a zero skin: once
    any fluid particle has moved)."""
    limit = 0.5 * prm.skin * prm.support_radius
    limit2 = limit * limit
    for i in range(n_fluid):
        a = fluid_list[i]
        d0 = x[a, 0] - x_build[a, 0]
        d1 = x[a, 1] - x_build[a, 1]
        if d0 * d0 + d1 * d1 > limit2:
            return True
    return False


class FluidParams(NamedTuple):
    """The models of a :class:`~sphlab.physics.models.FluidModel` flattened for the compiled loops
    (Numba's parallel loops take a flat tuple of scalars): SI units, flags 0/1, the choices as
    the small integers of their tables. Made by :meth:`of`; fields as the groups name them."""

    h: float
    support_radius: float
    rho0: float
    b: float  # Tait B (Pa)
    gamma: float
    c0: float
    gx: float
    gy: float
    mu: float
    alpha: float
    beta: float
    delta: float
    delta_form: int  # DENSITY_DIFFUSION code
    cspm_density: int
    cspm_gradient: int
    cspm_threshold: float
    free_surface_zero_pressure: int
    fluid_pass: int  # 1: the fluid sums are made each evaluation (needed by CSPM, free surface)
    free_surface_threshold: float
    wall_model: int  # WALL_MODELS code
    lj_d: float
    lj_r0: float
    restitution: float
    cfl: float
    integrator: int  # INTEGRATORS code
    zero_negative_pressure: int = 0  # 1: p = max(p, 0) for the fluid (no tension)
    skin: float = 0.0  # the pair lists' skin, a fraction of the support radius (NEIGHBOUR_SKIN); set by `of`

    @classmethod
    def of(cls, model: FluidModel) -> "FluidParams":
        """The compiled form of ``model`` (every number a float, every flag and choice an int,
        so that every case compiles the same specialisations)."""
        sm, eos, av, dd = model.smoothing, model.eos, model.artificial_viscosity, model.density_diffusion
        cspm, fs, walls, ts = model.cspm, model.free_surface, model.walls, model.time_stepping
        form = DENSITY_DIFFUSION[dd.form]
        return cls(
            h=float(sm.h), support_radius=float(sm.support_radius), rho0=float(eos.rho0), b=float(eos.b),
            gamma=float(eos.gamma), c0=float(eos.c0), gx=float(model.gravity[0]), gy=float(model.gravity[1]),
            mu=float(model.laminar_viscosity.mu), alpha=float(av.alpha), beta=float(av.beta),
            delta=float(dd.delta) if form else 0.0, delta_form=form, cspm_density=int(cspm.density),
            cspm_gradient=int(cspm.gradient), cspm_threshold=float(cspm.threshold),
            free_surface_zero_pressure=int(fs.zero_pressure),
            fluid_pass=int(cspm.density or cspm.gradient or fs.zero_pressure),
            free_surface_threshold=float(fs.threshold), wall_model=WALL_MODELS[walls.model],
            lj_d=float(walls.lj_d), lj_r0=float(walls.lj_r0), restitution=float(walls.restitution),
            cfl=float(ts.cfl), integrator=INTEGRATORS[ts.integrator],
            zero_negative_pressure=int(eos.negative_pressure == "zero"), skin=NEIGHBOUR_SKIN)


# -- the sorted state --------------------------------------------------------------------------


class SortedState(NamedTuple):
    """The particles inside a compiled call, physically ordered by (cell, index): the loops read
    neighbours as contiguous runs of memory. ``index`` is each particle's row in the
    :class:`~sphlab.particles.Particles` arrays (which stay in that order outside the calls);
    ``cell`` its cell. ``x_start .. e_start`` hold the state at the start of a step (two-stage updates);
    ``acc, drho, de`` the latest rates."""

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
    cspm_inv: np.ndarray  # (n, 4) inverse CSPM moment matrix (fluid)
    identity: np.ndarray  # 0, 1, ..., n - 1: the particles' own order
    near: np.ndarray  # (threads, width) neighbour lists of the pair loops, one row per thread; unsigned,
    # so that the loads through them need no negative-index wraparound
    most_in_cell: np.ndarray  # (1,) the most particles in one cell (bounds a block's candidates)
    grid_cell: np.ndarray  # (n, 2) column and row of each particle's cell in the whole grid, before the sort
    x_build: np.ndarray  # (n, 2) positions (in cell order) at which the pair lists were built
    pair_start: np.ndarray  # (n + 1,) fluid particle i's pairs are pairs[pair_start[i]:pair_start[i + 1]]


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


class GridShape(NamedTuple):
    """The cell grid's geometry: the corner of its first cell (m), the cell size (m), the counts."""

    origin: np.ndarray
    cell_size: float
    nx: int
    ny: int


class Span(NamedTuple):
    """What one compiled call is asked for: from ``t0`` up to ``max_steps`` steps or to ``t_stop``
    (s), with the step ``dt_fixed`` (0: the CFL step); ``rates_ready``: the latest rates are those
    of the state (the predictor-corrector reuses them); ``moments_only``: no step, the free-surface
    indicator and flags of the state as it is (a snapshot's fields, :func:`free_surface_of`)."""

    t0: float
    t_stop: float
    max_steps: int
    dt_fixed: float
    rates_ready: bool
    moments_only: bool = False


SPARE_CELLS = 2**20  # cells of the fluid's grid beyond 16 per particle (CellGrid.for_box)
NEAR_WIDTH = 256  # candidates per block the neighbour lists hold without a wider buffer (~40 usual)
NEIGHBOUR_SKIN = 0.15
"""The skin of the fluid's pair lists, as a fraction of the kernel's support radius: each fluid
particle's list holds the particles within (1 + skin) support radii, and serves every step until
some fluid particle has moved by half the skin (Verlet 1967): no pair within the support can be
missing until then. Chosen by measurement (see docs/time_stepping.md)."""


def work_arrays(n: int, ncell: int) -> Work:
    """The work arrays; the per-cell ones in 4 bytes (a grid can have up to ~16 cells per particle),
    with room for the window's cells and its last cell (:func:`sort_by_cell`)."""
    per_cell = np.int32 if n < 2**31 - 1 else np.int64
    return Work(np.zeros(n, np.int64), np.zeros(ncell + 2, per_cell), np.zeros(ncell + 2, per_cell),
                np.zeros(ncell + 1, per_cell), np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n, np.int64),
                np.zeros(n), np.zeros(n), np.zeros(n), np.ones(n), np.zeros(n), np.zeros((n, 4)),
                np.arange(n, dtype=np.int64), np.zeros((numba.config.NUMBA_NUM_THREADS, NEAR_WIDTH), np.uint64),
                np.zeros(1, np.int64), np.zeros((n, 2), np.int32), np.zeros((n, 2)), np.zeros(n + 1, np.int64))


@jit(parallel=True)
def grid_cells(x, origin, cell_size, nx, ny, grid_cell):
    """Column and row of the cell of each particle in the whole grid (:func:`cell_coords`), in
    parallel: the floating-point part of the sort, done once per particle (computing it twice,
    serially, was a third of the sort)."""
    for a in prange(x.shape[0]):
        i, j = cell_coords(x[a, 0], x[a, 1], origin, cell_size, nx, ny)
        grid_cell[a, 0] = i
        grid_cell[a, 1] = j


@jit()
def sort_by_cell(x, kind, index, origin, cell_size, nx, ny, adami, cell_of, cell_start, fluid_start, fill,
                 perm, fluid_list, wall_list, most_in_cell, grid_cell):
    """Counting sort of the particles into the cells of the fluid's window, in the stable
    (cell, index) order whatever the order they come in: ``perm[k]`` is the particle that goes to
    position k. Also lists the fluid particles and the dummy particles that have fluid in their
    block of cells (the others see no fluid: their Adami pressure is zero, and they are skipped).
    Returns the two list lengths and the window's width in cells. ``grid_cell``: room for each
    particle's cell in the whole grid (:func:`grid_cells`).

    The window is the part of the grid (``nx`` by ``ny`` cells) that the fluid's cells span, with
    2 REACH cells more on each side (clamped to the grid): every neighbour of a fluid particle,
    and every fluid neighbour of a wall particle, lies in it, and so does every block walked, so
    that the particles beyond it (walls far from the water) are put in one last cell, never
    walked, and the sort touches the window's cells only, not the whole grid's. Within the window
    the order is the grid's row-major (row, column, index) order, whatever the window's size."""
    n = x.shape[0]
    grid_cells(x, origin, cell_size, nx, ny, grid_cell)
    i0 = nx
    i1 = -1
    j0 = ny
    j1 = -1
    for a in range(n):
        if kind[a] == FLUID:
            i0 = min(i0, grid_cell[a, 0])
            i1 = max(i1, grid_cell[a, 0])
            j0 = min(j0, grid_cell[a, 1])
            j1 = max(j1, grid_cell[a, 1])
    if i1 < 0:  # no fluid: the whole grid
        i0, i1, j0, j1 = 0, nx - 1, 0, ny - 1
    else:
        i0 = max(i0 - 2 * REACH, 0)
        i1 = min(i1 + 2 * REACH, nx - 1)
        j0 = max(j0 - 2 * REACH, 0)
        j1 = min(j1 + 2 * REACH, ny - 1)
    wnx = i1 - i0 + 1
    wny = j1 - j0 + 1
    beyond = wnx * wny  # the last cell: the particles beyond the window
    cell_start[:beyond + 2] = 0
    fluid_start[:beyond + 2] = 0
    for a in range(n):
        i = grid_cell[a, 0]
        j = grid_cell[a, 1]
        c = (j - j0) * wnx + (i - i0) if i0 <= i <= i1 and j0 <= j <= j1 else beyond
        cell_of[a] = c
        cell_start[c + 1] += 1
        if kind[a] == FLUID:
            fluid_start[c + 1] += 1
    most = 0
    for c in range(beyond + 1):
        if c < beyond:  # (the last cell is never walked)
            most = max(most, cell_start[c + 1])
        cell_start[c + 1] += cell_start[c]
        fluid_start[c + 1] += fluid_start[c]
        fill[c] = cell_start[c]
    most_in_cell[0] = most
    for a in range(n):
        c = cell_of[a]
        perm[fill[c]] = a
        fill[c] += 1
    # within a cell, ascending index: the runs are short and nearly sorted (insertion sort)
    for k in range(1, n):
        a = perm[k]
        c = cell_of[a]
        j = k - 1
        while j >= 0 and cell_of[perm[j]] == c and index[perm[j]] > index[a]:
            perm[j + 1] = perm[j]
            j -= 1
        perm[j + 1] = a
    n_fluid = 0
    n_wall = 0
    for k in range(n):
        a = perm[k]
        if kind[a] == FLUID:
            fluid_list[n_fluid] = k
            n_fluid += 1
        elif kind[a] == VIRTUAL and adami:
            c = cell_of[a]
            if c == beyond or not (REACH <= c % wnx < wnx - REACH and REACH <= c // wnx < wny - REACH):
                continue  # no fluid within REACH cells (the fluid lies 2 REACH cells inside the window)
            for dj in range(-REACH, REACH + 1):
                lo, hi = block_row(fluid_start, c, wnx, dj)
                if hi > lo:
                    wall_list[n_wall] = k
                    n_wall += 1
                    break
    return n_fluid, n_wall, wnx


@jit(inline=True)
def particle_eos(rho_k, p_k, kind_k, prm, clamp, reset_walls):
    """(rho, p) of one particle at the start of an evaluation: the fluid's Tait pressure (paper
    eq. 19; zero for negative pressures where ``clamp``); for the Adami dummy particles with
    ``reset_walls``, the wall state with no fluid near (p = 0), which :func:`wall_pressure_pass`
    then sets for those that have fluid near."""
    if kind_k == FLUID:
        p_k = tait_pressure(rho_k, prm.rho0, prm.b, prm.gamma)
        if clamp:
            p_k = max(p_k, 0.0)
    elif kind_k == VIRTUAL and prm.wall_model == WALL_ADAMI and reset_walls:
        p_k = 0.0
        rho_k = tait_density(0.0, prm.rho0, prm.b, prm.gamma)
    return rho_k, p_k


@jit(parallel=True)
def refresh_state(rho, p, m, kind, p_rho2, volume, prm, clamp):
    """What a sort does on the way (:func:`gather_state`), for an evaluation of the state in the
    cell order it has (its pair lists still hold): the equation of state, the provisional wall
    state and the per-particle factors p / rho^2 and m / rho."""
    for k in prange(rho.shape[0]):
        rho_k, p_k = particle_eos(rho[k], p[k], kind[k], prm, clamp, True)
        rho[k] = rho_k
        p[k] = p_k
        p_rho2[k] = p_k / (rho_k * rho_k)
        volume[k] = m[k] / rho_k


@jit(parallel=True)
def gather_state(perm, cell_of, x, v, rho, e, p, m, x_start, v_start, rho_start, e_start, acc, drho, de, kind, index,
                 free_surface, to_x, to_v, to_rho, to_e, to_p, to_m, to_x_start, to_v_start, to_rho_start, to_e_start, to_acc,
                 to_drho, to_de, to_kind, to_index, to_free_surface, to_cell, p_rho2, volume, prm, clamp,
                 reset_walls, with_rates):
    """Permute the state into cell order (``d*`` = ``src[perm]``), with the equation of state
    (paper eq. 19) of the fluid on the way, the provisional Adami wall state (p = 0, the wall
    pressure with no fluid near: :func:`wall_pressure_pass` sets the others) and the
    per-particle factors p / rho^2 and m / rho of the pair sums. ``reset_walls`` False keeps the
    wall state as it is (for the fluid sums alone). ``with_rates`` False: the rates are not
    carried (an evaluation follows and sets the fluid's; every other particle's are zero).

    Two dimensions written out, and the source row taken unsigned (it is never negative): the
    loads then need no negative-index wraparound (68 -> 43 us at 2,300 particles, one thread)."""
    for k in prange(perm.shape[0]):
        a = np.uint64(perm[k])
        to_x[k, 0] = x[a, 0]
        to_x[k, 1] = x[a, 1]
        to_v[k, 0] = v[a, 0]
        to_v[k, 1] = v[a, 1]
        to_x_start[k, 0] = x_start[a, 0]
        to_x_start[k, 1] = x_start[a, 1]
        to_v_start[k, 0] = v_start[a, 0]
        to_v_start[k, 1] = v_start[a, 1]
        if with_rates:
            to_acc[k, 0] = acc[a, 0]
            to_acc[k, 1] = acc[a, 1]
            to_drho[k] = drho[a]
            to_de[k] = de[a]
        else:
            to_acc[k, 0] = 0.0
            to_acc[k, 1] = 0.0
            to_drho[k] = 0.0
            to_de[k] = 0.0
        ka = kind[a]
        rho_k, p_k = particle_eos(rho[a], p[a], ka, prm, clamp, reset_walls)
        to_rho[k] = rho_k
        to_p[k] = p_k
        to_e[k] = e[a]
        to_m[k] = m[a]
        to_rho_start[k] = rho_start[a]
        to_e_start[k] = e_start[a]
        to_kind[k] = ka
        to_index[k] = index[a]
        to_free_surface[k] = free_surface[a]
        to_cell[k] = cell_of[a]
        p_rho2[k] = p_k / (rho_k * rho_k)
        volume[k] = m[a] / rho_k


@jit(parallel=True, vectorise=True)
def wall_pressure_pass(x, rho, p, m, kind, cell, cell_start, nx, kernel, prm, wall_list, n_wall,
                       p_rho2, volume, near):
    """Pressure and density of the dummy wall particles that have fluid near (Adami, Hu & Adams
    2012, eq. 27, and the Tait equation solved for rho): a gather over fluid neighbours only,
    so each wall particle can write its own values at once."""
    literally(kernel)
    h = prm.h
    support2 = prm.support_radius * prm.support_radius
    for i in prange(n_wall):
        a = wall_list[i]
        xa0 = x[a, 0]
        xa1 = x[a, 1]
        row = near[numba.get_thread_id()]
        count = neighbours_in_support(x, a, kind, cell, cell_start, nx, support2, FLUID, -1, False, row)
        sum_w = 0.0
        sum_pw = 0.0
        sum_rgw = 0.0
        for k in range(count):
            b = row[k]
            rx = xa0 - x[b, 0]
            ry = xa1 - x[b, 1]
            wab = kernel_w(kernel, np.sqrt(rx * rx + ry * ry), h)
            sum_w += wab
            sum_pw += p[b] * wab
            sum_rgw += rho[b] * (prm.gx * rx + prm.gy * ry) * wab
        p_a = adami_wall_pressure(sum_pw, sum_rgw, sum_w)
        rho_a = tait_density(p_a, prm.rho0, prm.b, prm.gamma)
        p[a] = p_a
        rho[a] = rho_a
        p_rho2[a] = p_a / (rho_a * rho_a)
        volume[a] = m[a] / rho_a


@jit(parallel=True, vectorise=True)
def fluid_moments_pass(x, volume, m, kind, cell, cell_start, nx, kernel, prm, fluid_list, n_fluid,
                       div_r, shepard, rho_cspm, cspm_inv, near):
    """Sums over the SPH neighbours of each fluid particle (itself included): the free-surface
    indicator div r = sum_b V_b (x_b - x_a) . grad_w_ab (Lee et al. 2008), the Shepard sum, the
    CSPM density and the inverse CSPM moment matrix (Chen, Beraun & Carney 1999)."""
    literally(kernel)
    h = prm.h
    support2 = prm.support_radius * prm.support_radius
    for i in prange(n_fluid):
        a = fluid_list[i]
        xa0 = x[a, 0]
        xa1 = x[a, 1]
        row = near[numba.get_thread_id()]
        count = neighbours_in_support(x, a, kind, cell, cell_start, nx, support2, -1, WALL, True, row)
        sum_w = 0.0
        sum_mw = 0.0
        div = 0.0
        m00 = 0.0
        m01 = 0.0
        m10 = 0.0
        m11 = 0.0
        for k in range(count):
            b = row[k]
            rx = xa0 - x[b, 0]
            ry = xa1 - x[b, 1]
            r = np.sqrt(rx * rx + ry * ry)
            wab = kernel_w(kernel, r, h)
            vb = volume[b]  # m_b / rho_b, made by the sort (and the wall pass) with rho_b
            f = kernel_dwdr(kernel, r, h) / max(r, 1e-12 * h)
            gw0 = f * rx
            gw1 = f * ry
            div += div_r_ab(vb, rx, ry, gw0, gw1)  # Lee et al. (2008)
            sum_w += vb * wab  # Shepard sum
            sum_mw += m[b] * wab  # CSPM density numerator (Chen et al. 1999, eq. 12)
            d00, d01, d10, d11 = cspm_moment_ab(vb, gw0, gw1, rx, ry)
            m00 += d00
            m01 += d01
            m10 += d10
            m11 += d11
        div_r[a] = div
        shepard[a] = sum_w
        rho_cspm[a] = sum_mw / sum_w
        i00, i01, i10, i11 = invert_2x2(m00, m01, m10, m11)
        cspm_inv[a, 0] = i00
        cspm_inv[a, 1] = i01
        cspm_inv[a, 2] = i10
        cspm_inv[a, 3] = i11


@jit(inline=True)
def near_planes(x, a, planes, distance):
    """True if particle a is closer than ``distance`` to a collision plane."""
    for k in range(planes.shape[0]):
        d = (x[a, 0] - planes[k, 0]) * planes[k, 2] + (x[a, 1] - planes[k, 1]) * planes[k, 3]
        if d < distance:
            return True
    return False


@jit(inline=True)
def is_free_surface(x, a, div_r, planes, prm):
    """Particle a (fluid) is at the free surface: its position divergence ``div_r`` is below the
    threshold (Lee et al. 2008), and it is not within a support radius of a collision plane,
    whose wall truncates its kernel, not the surface."""
    return div_r < prm.free_surface_threshold and not near_planes(x, a, planes, prm.support_radius)


@jit(parallel=True)
def apply_fluid_moments(x, rho, rho_start, p, m, free_surface, div_r, rho_cspm, planes, prm, fluid_list, n_fluid,
                        p_rho2, volume):
    """Use the fluid sums: CSPM density (Chen et al. 1999, eq. 12) and its Tait pressure, the
    free-surface flag (:func:`is_free_surface`) and the paper's zero pressure there, no tension
    if asked.

    The CSPM density replaces the density of the state it is evaluated at. In a two-stage step
    (evaluated at mid-step) the start-of-step density ``rho_start``, from which the corrector
    integrates, is shifted by the same correction, so that the correction reaches the density
    the step ends with (a one-stage step copies rho_start after the evaluation: no effect there)."""
    for i in prange(n_fluid):
        a = fluid_list[i]
        if prm.cspm_density:
            rho_start[a] += rho_cspm[a] - rho[a]
            rho[a] = rho_cspm[a]
            p[a] = tait_pressure(rho[a], prm.rho0, prm.b, prm.gamma)
        fs = is_free_surface(x, a, div_r[a], planes, prm)
        free_surface[a] = 1 if fs else 0
        if fs and prm.free_surface_zero_pressure:
            p[a] = 0.0
        if prm.zero_negative_pressure:
            p[a] = max(p[a], 0.0)
        p_rho2[a] = p[a] / (rho[a] * rho[a])
        volume[a] = m[a] / rho[a]


@jit(parallel=True)
def free_surface_of(x, kind, index, div_r, planes, prm, free_surface_out, div_r_out):
    """The free-surface flags of the sorted state (:func:`is_free_surface`) and div r itself,
    written in the particles' order (``index``); zero for the other particles."""
    for k in prange(x.shape[0]):
        a = index[k]
        fluid = kind[k] == FLUID
        div_r_out[a] = div_r[k] if fluid else 0.0
        fs = fluid and is_free_surface(x, k, div_r[k], planes, prm)
        free_surface_out[a] = 1 if fs else 0


@jit(inline=True)
def rate_sums(pairs, lo, hi, a, x, v, rho, p, m, kind, p_rho2, volume, kernel, terms, prm, hydro_factor, acc0, acc1,
              use_cspm):
    """The sums of :func:`rates_pass` over the pair list ``pairs[lo:hi]`` of fluid particle ``a``:
    continuity (eq. 3) with the optional density diffusion, momentum (eq. 4: pressure, or with
    ``use_cspm`` the CSPM pressure sums q_a = sum_b V_b (p_b - p_a) grad_w_ab; Monaghan's
    artificial viscosity, eq. 8; Morris's laminar viscosity) added to ``acc0, acc1``, energy
    (eq. 5). Returns (drho, de, acc0, acc1, q0, q1).

    The list holds the particles within the support and its skin: the pairs beyond the support
    add exactly zero (each term has a factor grad_w_ab, and every kernel's dW/dr is zero there), so
    the loop has no branch and vectorises (:data:`sphlab._jit.VECTORISE`). r^2 is floored at
    1e-300 so that two particles at the same place add zero too (dW/dr / r is then 0, not 0/0)."""
    h = prm.h
    xa0 = x[a, 0]
    xa1 = x[a, 1]
    va0 = v[a, 0]
    va1 = v[a, 1]
    rho_a = rho[a]
    p_a = p[a]
    pr_a = p_rho2[a]
    drho_a = 0.0
    de_a = 0.0
    gp0 = 0.0
    gp1 = 0.0
    for k in range(lo, hi):
        b = np.uint64(pairs[k])
        rx = xa0 - x[b, 0]
        ry = xa1 - x[b, 1]
        r2 = max(rx * rx + ry * ry, 1e-300)
        r = np.sqrt(r2)
        f = kernel_dwdr(kernel, r, h) / r
        gw0 = f * rx  # grad_w_ab
        gw1 = f * ry
        vx = va0 - v[b, 0]  # v_ab
        vy = va1 - v[b, 1]
        m_b = m[b]
        rho_b = rho[b]
        v_dot_gw = vx * gw0 + vy * gw1
        inv_eta = inv_r2_eta2(r2, h)
        drho_a += continuity_ab(m_b, v_dot_gw)  # eq. (3)
        if (terms & TERM_DENSITY_DIFFUSION) != 0:
            hydro = hydro_factor * (prm.gx * rx + prm.gy * ry)
            fluid_b = 1.0 if kind[b] == FLUID else 0.0  # between fluid particles only
            drho_a += fluid_b * density_diffusion_ab(rho_a, rho_b, volume[b], rx * gw0 + ry * gw1, inv_eta,
                                                     hydro, prm.delta, h, prm.c0)
        pi_ab = monaghan_pi_ab(vx * rx + vy * ry, inv_eta, h, prm.c0, 0.5 * (rho_a + rho_b),
                               prm.alpha, prm.beta)  # eq. (8)
        s_ab, q_ab = momentum_ab(m_b, pr_a, p_rho2[b], pi_ab, use_cspm, volume[b], p_a, p[b])  # eq. (4)
        acc0 -= s_ab * gw0
        acc1 -= s_ab * gw1
        if use_cspm:
            gp0 += q_ab * gw0
            gp1 += q_ab * gw1
        if (terms & TERM_VISCOSITY) != 0:
            k_visc = morris_viscosity_ab(m_b, prm.mu, prm.mu, rho_a, rho_b, rx * gw0 + ry * gw1, inv_eta)
            acc0 += k_visc * vx
            acc1 += k_visc * vy
        de_a += energy_rate_ab(m_b, pr_a, p_rho2[b], pi_ab, v_dot_gw)  # eq. (5)
    return drho_a, de_a, acc0, acc1, gp0, gp1


@jit(parallel=True, vectorise=True)
def rates_pass(x, v, rho, p, m, kind, cell, cell_start, nx, kernel, terms, prm, shepard, cspm_inv, p_rho2,
               volume, drho, acc, de, fluid_list, n_fluid, near, pair_start, pairs):
    """Continuity (eq. 3), momentum (eq. 4) and energy (eq. 5) rates of the fluid particles, over
    their pair lists (:func:`build_pairs`).

    ``terms`` (a compile-time constant, see :func:`terms_of`) says which optional terms the case
    uses; the others are compiled out. The repulsive force of the WALL particles (Lennard-Jones)
    is summed over the neighbours of the block of cells (the pair lists leave those particles
    out); the sums over the pair lists vectorise."""
    literally(kernel)
    literally(terms)
    support2 = prm.support_radius * prm.support_radius
    hydro_factor = prm.rho0 / (prm.c0 * prm.c0) if prm.delta_form == 2 else 0.0
    lj_walls = (terms & TERM_LENNARD_JONES) != 0
    for i in prange(n_fluid):
        a = fluid_list[i]
        xa0 = x[a, 0]
        xa1 = x[a, 1]
        use_cspm = (terms & TERM_CSPM) != 0 and shepard[a] < prm.cspm_threshold
        row = near[numba.get_thread_id()]
        acc0 = 0.0
        acc1 = 0.0
        if lj_walls:  # Liu & Liu (2003), eq. 4.93
            count = neighbours_in_support(x, a, kind, cell, cell_start, nx, support2, WALL, -1, False, row)
            for k in range(count):
                b = row[k]
                rx = xa0 - x[b, 0]
                ry = xa1 - x[b, 1]
                f_lj = lennard_jones_ab(np.sqrt(rx * rx + ry * ry), prm.lj_d, prm.lj_r0)
                acc0 += f_lj * rx
                acc1 += f_lj * ry
        lo = np.uint64(pair_start[i])
        hi = np.uint64(pair_start[i + 1])
        # two copies of the pair loop, each with its CSPM choice fixed, so that each vectorises
        # (one loop with the choice inside it ran 1.4 times slower, even where no particle used CSPM)
        if use_cspm:
            drho_a, de_a, acc0, acc1, gp0, gp1 = rate_sums(pairs, lo, hi, a, x, v, rho, p, m, kind, p_rho2, volume,
                                                           kernel, terms, prm, hydro_factor, acc0, acc1, True)
        else:
            drho_a, de_a, acc0, acc1, gp0, gp1 = rate_sums(pairs, lo, hi, a, x, v, rho, p, m, kind, p_rho2, volume,
                                                           kernel, terms, prm, hydro_factor, acc0, acc1, False)
        if use_cspm:  # eq. (4) with the CSPM pressure gradient
            da0, da1 = cspm_pressure_acceleration(cspm_inv[a, 0], cspm_inv[a, 1], cspm_inv[a, 2], cspm_inv[a, 3],
                                                  gp0, gp1, rho[a])
            acc0 += da0
            acc1 += da1
        acc0 += prm.gx  # gravity, eq. (4)
        acc1 += prm.gy
        drho[a] = drho_a
        acc[a, 0] = acc0
        acc[a, 1] = acc1
        de[a] = de_a


@jit()
def sort_into(src, dst, w, grid, prm, reset_walls=True):
    """Sort the state ``src`` into ``dst`` by (cell, index), with the equation of state and the
    per-particle factors, but not the rates (the evaluation that follows every such sort sets
    them); returns the lengths of the fluid and wall lists."""
    adami = prm.wall_model == WALL_ADAMI
    clamp = prm.zero_negative_pressure != 0 and prm.fluid_pass == 0
    n_fluid, n_wall, nx = sort_by_cell(src.x, src.kind, src.index, grid.origin, grid.cell_size, grid.nx, grid.ny, adami,
                                   w.cell_of, w.cell_start, w.fluid_start, w.fill, w.perm, w.fluid_list, w.wall_list,
                                   w.most_in_cell, w.grid_cell)
    gather_state(w.perm, w.cell_of, src.x, src.v, src.rho, src.e, src.p, src.m, src.x_start, src.v_start, src.rho_start,
                 src.e_start, src.acc, src.drho, src.de, src.kind, src.index, src.free_surface,
                 dst.x, dst.v, dst.rho, dst.e, dst.p, dst.m, dst.x_start, dst.v_start, dst.rho_start, dst.e_start, dst.acc,
                 dst.drho, dst.de, dst.kind, dst.index, dst.free_surface, dst.cell, w.p_rho2, w.volume, prm,
                 clamp, reset_walls, False)
    return n_fluid, n_wall, nx


@jit()
def evaluate(s, w, n_fluid, n_wall, nx, kernel, terms, prm, planes, pairs):
    """One rate evaluation of the sorted state ``s`` (its pair lists ``w.pair_start``, ``pairs``
    built): the dummy-wall pressure, the fluid sums where CSPM or the free surface need them, then
    the rates."""
    literally(kernel)
    literally(terms)
    near = near_buffer(w.near, w.most_in_cell, s.x.shape[0])
    if n_wall > 0:
        wall_pressure_pass(s.x, s.rho, s.p, s.m, s.kind, s.cell, w.cell_start, nx, kernel, prm, w.wall_list,
                           n_wall, w.p_rho2, w.volume, near)
    if prm.fluid_pass:
        fluid_moments_pass(s.x, w.volume, s.m, s.kind, s.cell, w.cell_start, nx, kernel, prm, w.fluid_list,
                           n_fluid, w.div_r, w.shepard, w.rho_cspm, w.cspm_inv, near)
        apply_fluid_moments(s.x, s.rho, s.rho_start, s.p, s.m, s.free_surface, w.div_r, w.rho_cspm, planes, prm,
                            w.fluid_list, n_fluid, w.p_rho2, w.volume)
    rates_pass(s.x, s.v, s.rho, s.p, s.m, s.kind, s.cell, w.cell_start, nx, kernel, terms, prm, w.shepard,
               w.cspm_inv, w.p_rho2, w.volume, s.drho, s.acc, s.de, w.fluid_list, n_fluid, near, w.pair_start, pairs)


@jit()
def sort_particles_into(own, dst, w, grid, prm, reset_walls=True):
    """:func:`sort_into` from the particles' own arrays ``own`` (:class:`ParticleArrays`, in the
    index order) and the latest rates: the state at the start of a compiled call."""
    return sort_own_by(own.x, own, dst, w, grid, prm, reset_walls)


@jit()
def sort_own_by(x_cells, own, dst, w, grid, prm, reset_walls):
    """:func:`sort_particles_into`, the cells taken from the positions ``x_cells`` (in the
    particles' order) instead of the particles' own."""
    adami = prm.wall_model == WALL_ADAMI
    clamp = prm.zero_negative_pressure != 0 and prm.fluid_pass == 0
    n_fluid, n_wall, nx = sort_by_cell(x_cells, own.kind, w.identity, grid.origin, grid.cell_size, grid.nx, grid.ny, adami,
                                   w.cell_of, w.cell_start, w.fluid_start, w.fill, w.perm, w.fluid_list, w.wall_list,
                                   w.most_in_cell, w.grid_cell)
    gather_state(w.perm, w.cell_of, own.x, own.v, own.rho, own.e, own.p, own.m, own.x, own.v, own.rho, own.e, own.acc,
                 own.drho, own.de, own.kind, w.identity, own.free_surface,
                 dst.x, dst.v, dst.rho, dst.e, dst.p, dst.m, dst.x_start, dst.v_start, dst.rho_start, dst.e_start, dst.acc,
                 dst.drho, dst.de, dst.kind, dst.index, dst.free_surface, dst.cell, w.p_rho2, w.volume, prm,
                 clamp, reset_walls, True)
    return n_fluid, n_wall, nx


@jit()
def sort_as_built(own, dst, w, grid, prm, x_build, skip_kind, pairs):
    """The state at the start of a compiled call: the particles' own arrays ``own`` sorted into
    ``dst`` in the cell order of the latest build of the pair lists, whose positions ``x_build``
    (in the particles' order) the call is given, and the pair lists built again from them. The
    lists and the order are then those that the run had at this step, however its steps were
    split between calls or resumed (a sort by the current positions would give others, and other
    last bits of the sums). Returns the list lengths, the window's width and ``pairs``."""
    n_fluid, n_wall, nx = sort_own_by(x_build, own, dst, w, grid, prm, True)
    for k in range(w.perm.shape[0]):
        a = w.perm[k]
        w.x_build[k, 0] = x_build[a, 0]
        w.x_build[k, 1] = x_build[a, 1]
    pairs = build_pairs(w.x_build, dst.kind, dst.cell, w.cell_start, nx, prm, skip_kind, w.fluid_list, n_fluid,
                        w.pair_start, pairs)
    return n_fluid, n_wall, nx, pairs


@jit()
def ready_to_evaluate(s, s2, w, grid, prm, skip_kind, pairs, n_fluid, n_wall, nx):
    """Before every evaluation of a call: where some fluid particle has moved past half the skin
    since the pair lists were built (:func:`moved_past_skin`), the sort into ``s2`` and new lists
    at the current positions; otherwise the state stays in its order and only gets its equation of
    state (:func:`refresh_state`). Returns (the sorted state, the other buffer, the list lengths,
    the window's width, ``pairs``, 1 if the lists were built again)."""
    if moved_past_skin(s.x, w.x_build, w.fluid_list, n_fluid, prm):
        n_fluid, n_wall, nx = sort_into(s, s2, w, grid, prm)
        s, s2 = s2, s
        w.x_build[:, :] = s.x
        pairs = build_pairs(s.x, s.kind, s.cell, w.cell_start, nx, prm, skip_kind, w.fluid_list, n_fluid,
                            w.pair_start, pairs)
        return s, s2, n_fluid, n_wall, nx, pairs, 1
    clamp = prm.zero_negative_pressure != 0 and prm.fluid_pass == 0
    refresh_state(s.rho, s.p, s.m, s.kind, w.p_rho2, w.volume, prm, clamp)
    return s, s2, n_fluid, n_wall, nx, pairs, 0


@jit(parallel=True)
def store_state(index, s_x, s_v, s_rho, s_e, s_p, s_free_surface, s_acc, s_drho, s_de, s_div_r,
                x, v, rho, e, p, kind, free_surface, acc, drho, de, div_r, prm):
    """Put the sorted state back into the particles' order; the fluid pressure from the final
    density (eq. 19)."""
    for k in prange(index.shape[0]):
        a = index[k]
        for d in range(x.shape[1]):
            x[a, d] = s_x[k, d]
            v[a, d] = s_v[k, d]
            acc[a, d] = s_acc[k, d]
        rho[a] = s_rho[k]
        e[a] = s_e[k]
        p[a] = tait_pressure(s_rho[k], prm.rho0, prm.b, prm.gamma) if kind[a] == FLUID else s_p[k]
        free_surface[a] = s_free_surface[k]
        drho[a] = s_drho[k]
        de[a] = s_de[k]
        div_r[a] = s_div_r[k] if kind[a] == FLUID else 0.0


@jit()
def store(s, w, own, prm, x_build):
    """The sorted state ``s`` back into the particles' arrays ``own``, and the positions of the
    pair lists' build into ``x_build`` (in the particles' order)."""
    store_state(s.index, s.x, s.v, s.rho, s.e, s.p, s.free_surface, s.acc, s.drho, s.de, w.div_r,
                own.x, own.v, own.rho, own.e, own.p, own.kind, own.free_surface, own.acc, own.drho, own.de, own.div_r,
                prm)
    for k in range(s.index.shape[0]):
        a = s.index[k]
        x_build[a, 0] = w.x_build[k, 0]
        x_build[a, 1] = w.x_build[k, 1]


@jit()
def advance_fluid(own, grid, kernel, terms, prm, s, s2, w, planes, span, x_build, pairs):
    """Advance the particles ``own`` (:class:`ParticleArrays`) by the steps ``span`` asks for
    (:class:`Span`); returns (steps, t, last dt, min dt, the pair lists' array, the builds of the
    pair lists, the call's first included). ``s``, ``s2``: the sorted state and the buffer it is sorted into; ``w``: the work
    arrays; ``planes``: the collision planes; ``x_build``: the positions of the latest build of the
    pair lists (in the particles' order, updated on return); ``pairs``: room for the lists.

    Integrators (``prm.integrator``): 0 forward Euler (the paper's), 1 symplectic Euler (kick
    then drift), 2 symplectic position Verlet (second order, two evaluations per step), 3 the
    predictor-corrector (second order, one evaluation per step: the predictor reuses the rates
    of the previous step's evaluation, which ``span.rates_ready`` says exist in ``own.acc`` ...).
    Before every evaluation the pair lists are built again, with a sort by cell, where a particle
    has moved past half their skin (:func:`ready_to_evaluate`).
    """
    literally(kernel)
    literally(terms)
    steps = 0
    builds = 0
    t = span.t0
    t_stop = span.t_stop
    max_steps = span.max_steps
    dt = span.dt_fixed
    dt_min = np.inf
    if span.moments_only:  # no step: the fluid sums of the state as it is, for a snapshot's fields
        n_fluid, n_wall, nx = sort_particles_into(own, s, w, grid, prm, False)
        near = near_buffer(w.near, w.most_in_cell, s.x.shape[0])
        fluid_moments_pass(s.x, w.volume, s.m, s.kind, s.cell, w.cell_start, nx, kernel, prm, w.fluid_list,
                           n_fluid, w.div_r, w.shepard, w.rho_cspm, w.cspm_inv, near)
        free_surface_of(s.x, s.kind, s.index, w.div_r, planes, prm, own.free_surface, own.div_r)
        return steps, t, dt, dt_min, pairs, builds
    skip_kind = WALL if (terms & TERM_LENNARD_JONES) != 0 else -1  # (their force is not summed over the lists)
    n_fluid, n_wall, nx, pairs = sort_as_built(own, s, w, grid, prm, x_build, skip_kind, pairs)
    builds = 1
    one_stage = prm.integrator <= 1
    if prm.integrator == 3 and not span.rates_ready and steps < max_steps and t_stop - t > 1e-12:
        s, s2, n_fluid, n_wall, nx, pairs, built = ready_to_evaluate(s, s2, w, grid, prm, skip_kind, pairs,
                                                                     n_fluid, n_wall, nx)
        builds += built
        evaluate(s, w, n_fluid, n_wall, nx, kernel, terms, prm, planes, pairs)  # rates at the initial state
    while steps < max_steps and t_stop - t > 1e-12:
        if one_stage or prm.integrator == 2:
            s, s2, n_fluid, n_wall, nx, pairs, built = ready_to_evaluate(s, s2, w, grid, prm, skip_kind, pairs,
                                                                         n_fluid, n_wall, nx)
            builds += built
            evaluate(s, w, n_fluid, n_wall, nx, kernel, terms, prm, planes, pairs)
        if span.dt_fixed <= 0.0:
            dt = stable_step(s.v, s.acc, s.kind, prm, prm.mu)
        dt = min(dt, t_stop - t)
        dt_min = min(dt_min, dt)
        if prm.integrator == 0:  # forward Euler: x += dt v^n, v += dt a^n
            drift_kick(s.x, s.v, s.rho, s.e, s.x_start, s.v_start, s.rho_start, s.e_start, s.acc, s.drho, s.de, w.fluid_list,
                       n_fluid, dt, dt, False)
        elif prm.integrator == 1:  # symplectic Euler: v += dt a^n, x += dt v^{n+1}
            drift_kick(s.x, s.v, s.rho, s.e, s.x_start, s.v_start, s.rho_start, s.e_start, s.acc, s.drho, s.de, w.fluid_list,
                       n_fluid, dt, dt, True)
        else:  # predictor to t + dt/2, rates there, corrector
            drift_kick(s.x, s.v, s.rho, s.e, s.x_start, s.v_start, s.rho_start, s.e_start, s.acc, s.drho, s.de, w.fluid_list,
                       n_fluid, 0.5 * dt, 0.5 * dt, False)
            if planes.shape[0] > 0:
                reflect_off_planes(s.x, s.v, s.kind, planes, prm.restitution)
            s, s2, n_fluid, n_wall, nx, pairs, built = ready_to_evaluate(s, s2, w, grid, prm, skip_kind, pairs,
                                                                         n_fluid, n_wall, nx)
            builds += built
            evaluate(s, w, n_fluid, n_wall, nx, kernel, terms, prm, planes, pairs)
            symplectic_corrector(s.x, s.v, s.rho, s.e, s.x_start, s.v_start, s.rho_start, s.e_start, s.acc, s.drho, s.de,
                                 w.fluid_list, n_fluid, dt)
        if planes.shape[0] > 0:
            reflect_off_planes(s.x, s.v, s.kind, planes, prm.restitution)
        steps += 1
        t += dt  # the same sequence of additions however the steps are split between calls
    store(s, w, own, prm, x_build)
    return steps, t, dt, dt_min, pairs, builds


@jit()
def evaluate_once(own, grid, kernel, terms, prm, s, w, planes, shepard_out, rho_cspm_out, cspm_inv_out, moments,
                  pairs):
    """One rate evaluation at the particles' state ``own``, results in the particles' order (for
    tests and the free-surface flags of snapshots). ``moments``: only the fluid sums (div r, CSPM).
    Returns the pair lists' array (``pairs``, or a longer one)."""
    literally(kernel)
    literally(terms)
    n_fluid, n_wall, nx = sort_particles_into(own, s, w, grid, prm, not moments)
    if moments:
        near = near_buffer(w.near, w.most_in_cell, s.x.shape[0])
        fluid_moments_pass(s.x, w.volume, s.m, s.kind, s.cell, w.cell_start, nx, kernel, prm, w.fluid_list,
                           n_fluid, w.div_r, w.shepard, w.rho_cspm, w.cspm_inv, near)
    else:
        skip_kind = WALL if (terms & TERM_LENNARD_JONES) != 0 else -1
        pairs = build_pairs(s.x, s.kind, s.cell, w.cell_start, nx, prm, skip_kind, w.fluid_list, n_fluid,
                            w.pair_start, pairs)
        evaluate(s, w, n_fluid, n_wall, nx, kernel, terms, prm, planes, pairs)
    for k in range(s.x.shape[0]):
        a = s.index[k]
        if s.kind[k] == FLUID:  # the fluid sums exist for the fluid only
            shepard_out[a] = w.shepard[k]
            rho_cspm_out[a] = w.rho_cspm[k]
            own.div_r[a] = w.div_r[k]
            for j in range(4):
                cspm_inv_out[a, j] = w.cspm_inv[k, j]
        if not moments:
            own.rho[a] = s.rho[k]
            own.p[a] = s.p[k]
            own.free_surface[a] = s.free_surface[k]
            own.drho[a] = s.drho[k]
            own.de[a] = s.de[k]
            for d in range(own.x.shape[1]):
                own.acc[a, d] = s.acc[k, d]
    return pairs


TERM_LENNARD_JONES = 1
TERM_VISCOSITY = 2
TERM_DENSITY_DIFFUSION = 4
TERM_CSPM = 8


def terms_of(prm: "FluidParams", has_walls: bool) -> int:
    """The optional terms of the rates pass a case uses, as bits of a compile-time constant:
    Lennard-Jones walls (if there are WALL particles), laminar viscosity (mu > 0), density
    diffusion, the CSPM pressure gradient."""
    return ((TERM_LENNARD_JONES if has_walls else 0) | (TERM_VISCOSITY if prm.mu > 0.0 else 0)
            | (TERM_DENSITY_DIFFUSION if prm.delta_form != 0 else 0) | (TERM_CSPM if prm.cspm_gradient else 0))


@dataclass
class WeaklyCompressible(Scheme):
    """Weakly compressible SPH scheme (paper Table 2)."""

    kernel: Kernel
    model: FluidModel
    domain: tuple  # (lower, upper) box of the cell grid (m)
    search: str = "grid"
    planes: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    v_expected: float = 0.0  # flow speed scale for the set-up CFL estimate (m/s)
    hydrostatic_offset: tuple | None = None  # (rho0 |g|, H): modified pressure -> p = P + rho0 g (H - y)
    density_band: tuple | None = None  # divergence when a fluid density leaves it (kg/m^3)

    name = "weakly_compressible"
    finished = False

    def __post_init__(self) -> None:
        """The run-time state, made by :meth:`prepare` (once the particles are known) and
        :meth:`set_dt`; the model in its compiled form."""
        self.params = FluidParams.of(self.model)
        self.grid: CellGrid | None = None
        self.grid_shape: GridShape | None = None  # its geometry, as the compiled calls take it
        self._own: ParticleArrays | None = None  # the arrays of the latest call (own_arrays)
        self.terms = 0  # the optional terms compiled in (terms_of)
        self.state: SortedState | None = None  # the particles in cell order ...
        self.state2: SortedState | None = None  # ... and the buffer they are sorted into
        self.work: Work | None = None
        self.drho: np.ndarray | None = None  # the rates of the latest evaluation, in the particles' order
        self.acc: np.ndarray | None = None
        self.de: np.ndarray | None = None
        self.div_r: np.ndarray | None = None
        self.x_build: np.ndarray | None = None  # positions at the pair lists' latest build
        self.pairs: np.ndarray | None = None  # the pair lists (build_pairs)
        self.list_builds = 0  # builds of the pair lists by this scheme's calls
        self._grid_skin = self.params.skin  # the skin the cells were sized for (prepare)
        self.rates_ready = False
        self.threads: ThreadChooser | None = None
        self.dt_min = np.inf
        self.dt_last: float | None = None
        self.n_steps_total = 0
        self.dt_fixed = 0.0  # 0: the CFL step

    def prepare(self, particles: Particles) -> None:
        n = particles.n
        # the compiled calls sort into self.work, touching only the cells near the fluid (sort_by_cell):
        # a grid of up to a million cells beyond 16 per particle costs memory (12 MB), not time
        prm = self.params
        if not math.isclose(prm.support_radius, self.kernel.radius(prm.h), rel_tol=1e-12):
            # (the pair lists reach beyond the support: the kernel must be zero there)
            raise ValueError(f"smoothing.support_radius = {prm.support_radius!r} m; expected the kernel's support "
                             f"radius {self.kernel.radius(prm.h)!r} m for h = {prm.h!r} m")
        # cells as wide as half the pair lists' radius: a block of cells holds every pair of a list
        # at its build, and every pair within the support while the lists serve (moved_past_skin)
        self._grid_skin = prm.skin
        radius = prm.support_radius * (1.0 + prm.skin)
        self.grid = CellGrid.for_box(self.domain[0], self.domain[1], radius, n, self.search, bins=False,
                                     spare_cells=SPARE_CELLS)
        self.grid_shape = GridShape(self.grid.origin, self.grid.cell_size, self.grid.nx, self.grid.ny)
        self.terms = terms_of(self.params, bool(np.any(particles.kind == WALL)))
        self.state = sorted_state(n, particles.dim)
        self.state2 = sorted_state(n, particles.dim)
        self.work = work_arrays(n, self.grid.nx * self.grid.ny)
        # the rates of the latest evaluation, in the particles' order (the predictor-corrector's
        # next step starts from them: they are part of the state, see state_arrays)
        self.drho = np.zeros(n)
        self.acc = np.zeros((n, particles.dim))
        self.de = np.zeros(n)
        self.div_r = np.zeros(n)
        # where the pair lists were last built (in the particles' order; part of the state, see
        # state_arrays), and room for the lists, made longer by the compiled calls as they need
        self.x_build = particles.x.copy()
        self.pairs = np.zeros(0, np.uint32 if n < 2**32 else np.uint64)
        self.list_builds = 0
        self.rates_ready = False
        self.threads = ThreadChooser(n)
        self.dt_min = np.inf
        self.dt_last = None
        self.n_steps_total = 0

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Arrays beyond the particles that a resume needs, by name: the latest rates, and the
        positions at the pair lists' latest build (the resumed run builds the same lists from them,
        in the same order, and sums the same pairs in the same order as the run it continues)."""
        return {"acc": self.acc, "drho": self.drho, "de": self.de, "x_build": self.x_build}

    def checkpoint_state(self) -> dict:
        """The run-time numbers a resume needs: whether the latest rates are there, the steps."""
        return {"terms": self.terms, "rates_ready": self.rates_ready, "dt_min": self.dt_min, "dt_last": self.dt_last,
                "n_steps_total": self.n_steps_total, "dt_fixed": self.dt_fixed}

    def restore_state(self, state: dict) -> None:
        self.terms = int(state["terms"])
        self.rates_ready = bool(state["rates_ready"])
        self.dt_min = float(state["dt_min"])
        self.dt_last = None if state["dt_last"] is None else float(state["dt_last"])
        self.n_steps_total = int(state["n_steps_total"])
        self.dt_fixed = float(state["dt_fixed"])

    def restore_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        own = self.state_arrays()
        for name, arr in arrays.items():
            own[name][...] = arr

    def stable_dt(self) -> float:
        """Set-up estimate of the CFL limit (acoustic with v_expected, viscous, force from |g|)."""
        prm = self.params
        dt = prm.cfl * prm.h / (prm.c0 + self.v_expected)
        g = float(np.hypot(prm.gx, prm.gy))
        if g > 0:
            dt = min(dt, 0.25 * np.sqrt(prm.h / g))
        if prm.mu > 0:
            dt = min(dt, 0.125 * prm.h ** 2 * prm.rho0 / prm.mu)
        return float(dt)

    def set_dt(self, dt: float | None) -> None:
        self.dt_fixed = 0.0 if dt is None else float(dt)

    def dt_used(self):
        if self.dt_fixed > 0:
            return self.dt_fixed
        return {"min": float(self.dt_min), "last": self.dt_last}

    def own_arrays(self, particles: Particles) -> ParticleArrays:
        """The particles' arrays and the scheme's latest rates, for the compiled calls (the same
        tuple call after call while the arrays are the same: the call then skips Numba's typing)."""
        p = particles
        arrays = (p.x, p.v, p.rho, p.p, p.m, p.e, p.kind, p.free_surface, self.acc, self.drho, self.de, self.div_r)
        if self._own is None or any(a is not b for a, b in zip(self._own, arrays)):
            self._own = ParticleArrays(*arrays)
        return self._own

    def _check_skin(self) -> None:
        """The cells were sized for the pair lists' skin at :meth:`prepare`: a wider skin since
        would need wider cells."""
        if self.params.skin != self._grid_skin:
            raise RuntimeError(f"the pair lists' skin is {self.params.skin!r}, the cells were made for "
                               f"{self._grid_skin!r}: call prepare() after changing it")

    def advance(self, particles: Particles, t: float, t_stop: float, max_steps: int):
        self._check_skin()
        threads = self.threads.pick()
        numba.set_num_threads(threads)
        tick = time.perf_counter()
        steps, t_new, dt_last, dt_min, self.pairs, builds = call_with_literals(
            advance_fluid, (2, 3), self.own_arrays(particles), self.grid_shape, self.kernel.code, self.terms,
            self.params, self.state, self.state2, self.work, self.planes,
            Span(t, t_stop, max_steps, self.dt_fixed, self.rates_ready, False), self.x_build, self.pairs)
        self.list_builds += int(builds)
        if self.threads.calls > 1:  # the first call loads (or compiles) the kernels
            self.threads.record(threads, time.perf_counter() - tick, steps)
        if steps:
            self.rates_ready = True
            self.dt_last = float(dt_last)
            self.dt_min = min(self.dt_min, float(dt_min))
        return steps, t_new

    def evaluate(self, particles: Particles, *, moments_only: bool = False) -> dict[str, np.ndarray]:
        """One rate evaluation at the particles' state (their p and rho are updated as the
        evaluation sets them); the rates and the fluid sums in the particles' order. With
        ``moments_only``, only the fluid sums (div r, Shepard, CSPM), nothing is changed."""
        n = particles.n
        out = {"drho": np.zeros(n), "acc": np.zeros((n, particles.dim)), "de": np.zeros(n),
               "shepard": np.zeros(n), "rho_cspm": np.zeros(n), "cspm_inv": np.zeros((n, 4)), "div_r": np.zeros(n)}
        rho, p, fs = (particles.rho.copy(), particles.p.copy(), particles.free_surface.copy()) if moments_only \
            else (particles.rho, particles.p, particles.free_surface)
        own = ParticleArrays(particles.x, particles.v, rho, p, particles.m, particles.e, particles.kind, fs,
                             out["acc"], out["drho"], out["de"], out["div_r"])
        self._check_skin()
        numba.set_num_threads(threads_for(n))
        self.pairs = call_with_literals(
            evaluate_once, (2, 3), own, self.grid_shape, self.kernel.code, self.terms, self.params, self.state,
            self.work, self.planes, out["shepard"], out["rho_cspm"], out["cspm_inv"], moments_only, self.pairs)
        return out

    def physical_pressure(self, particles: Particles) -> np.ndarray:
        """The pressure p: for the modified form P + rho0 g (H - y) (paper eq. 15), else p."""
        if self.hydrostatic_offset is None:
            return particles.p
        rho0_g, height = self.hydrostatic_offset
        return pressure_from_modified(particles.p, rho0_g, height, particles.x[:, 1])

    def detect_free_surface(self, particles: Particles) -> None:
        """Free-surface flags and div r of the current state (div r below the threshold, Lee et
        al. 2008), nothing else changed: a call of the time loop's compiled code that takes no
        step (:class:`Span` ``moments_only``). That code is loaded for the run anyway: one kernel
        fewer to load than with :func:`evaluate_once`, and no result arrays made per snapshot
        (the default dam break's whole run A/B 0.968)."""
        self._check_skin()
        numba.set_num_threads(threads_for(particles.n))
        call_with_literals(
            advance_fluid, (2, 3), self.own_arrays(particles), self.grid_shape, self.kernel.code, self.terms,
            self.params, self.state, self.state2, self.work, self.planes,
            Span(0.0, 0.0, 0, self.dt_fixed, self.rates_ready, True), self.x_build, self.pairs)

    def extra_fields(self, particles: Particles) -> dict:
        if not self.params.fluid_pass:
            self.detect_free_surface(particles)
        out = {"speed": np.hypot(particles.v[:, 0], particles.v[:, 1]), "div_r": self.div_r.copy()}
        if self.hydrostatic_offset is not None:
            out["p_total"] = self.physical_pressure(particles)
        return out

    def divergence_hint(self) -> str:
        prm = self.params
        limit = self.stable_dt()
        parts = []
        if self.dt_fixed > limit:
            parts.append(f"time.dt = {self.dt_fixed:g} s is above the CFL limit {limit:.3g} s (use \"auto\")")
        if self.v_expected > 0 and prm.c0 < 10 * self.v_expected:
            parts.append(f"c0 = {prm.c0:.3g} m/s is below 10 times the expected flow speed {self.v_expected:.3g} m/s")
        if prm.alpha == 0 and prm.delta == 0:
            parts.append("no artificial viscosity and no density diffusion damp the acoustic noise")
        if prm.integrator == 0:
            parts.append("forward Euler amplifies the acoustic mode (try time.integrator = \"symplectic\")")
        return ("Likely cause: " + "; ".join(parts) + ".") if parts else \
            "Likely cause: h/dx too small or a time step near the stability limit; try a smaller time.dt."
