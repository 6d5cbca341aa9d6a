"""The counting sort of the particles by cell, and the way back.

Inside a compiled call the particles live in a :class:`~.state.SortedState`, physically ordered
by cell (the stable (cell, particle index) order), so that the neighbour candidates of a
particle are a few contiguous runs of memory. Outside the calls they stay in their own order:
:func:`store` puts them back. The equation of state and the per-particle factors of the pair
sums are made on the way (:func:`gather_state`).

Cells are numbered x fastest, then y, then z (2 or 3 axes).
"""

from __future__ import annotations

import numpy as np

from ..._jit import jit, prange
from ...boundaries import WALL_ADAMI
from ...neighbours import REACH, axis_cell, block_row_of, block_rows, counting_sort
from ...particles import FLUID, VIRTUAL
from ...physics.eos import tait_density, tait_pressure
from ...vectors import load, store as store_vector


@jit(parallel=True)
def grid_cells(x, origin, cell_size, nx, ny, nz, grid_cell, dim):
    """The cell of each particle along each axis of the whole grid (:func:`axis_cell`), in
    parallel: the floating-point part of the sort, done once per particle."""
    for a in prange(x.shape[0]):
        grid_cell[a, 0] = axis_cell(x[a, 0], origin[0], cell_size, nx)
        grid_cell[a, 1] = axis_cell(x[a, 1], origin[1], cell_size, ny)
        if dim == 3:
            grid_cell[a, 2] = axis_cell(x[a, 2], origin[2], cell_size, nz)


@jit()
def fluid_window(kind, grid_cell, grid, dim):
    """The part of the grid that the fluid's cells span, with 2 REACH cells more on each side
    (clamped to the grid): (i0, wnx, j0, wny, k0, wnz), its first cell and width along each axis
    (k0 = 0, wnz = 1 in 2D). Every neighbour of a fluid particle, and every fluid neighbour of a
    wall particle, lies in it, and so does every block walked. With no fluid, the whole grid."""
    i0, i1, j0, j1, k0, k1 = grid.nx, -1, grid.ny, -1, grid.nz, -1
    for a in range(kind.shape[0]):
        if kind[a] == FLUID:
            i0 = min(i0, grid_cell[a, 0])
            i1 = max(i1, grid_cell[a, 0])
            j0 = min(j0, grid_cell[a, 1])
            j1 = max(j1, grid_cell[a, 1])
            if dim == 3:
                k0 = min(k0, grid_cell[a, 2])
                k1 = max(k1, grid_cell[a, 2])
    if i1 < 0:
        i0, i1, j0, j1, k0, k1 = 0, grid.nx - 1, 0, grid.ny - 1, 0, grid.nz - 1
    else:
        i0 = max(i0 - 2 * REACH, 0)
        i1 = min(i1 + 2 * REACH, grid.nx - 1)
        j0 = max(j0 - 2 * REACH, 0)
        j1 = min(j1 + 2 * REACH, grid.ny - 1)
        k0 = max(k0 - 2 * REACH, 0)
        k1 = min(k1 + 2 * REACH, grid.nz - 1)
    return i0, i1 - i0 + 1, j0, j1 - j0 + 1, k0, k1 - k0 + 1


@jit()
def sort_by_cell(x, kind, index, grid, adami, w, dim):
    """Counting sort of the particles into the cells of the fluid's window
    (:func:`fluid_window`), in the stable (cell, index) order whatever the order they come in:
    ``w.perm[k]`` is the particle that goes to position k. The particles beyond the window
    (walls far from the water) go to one last cell, never walked, so that the sort touches the
    window's cells only. Also lists the fluid particles and the dummy particles that have fluid
    in their block of cells (the others see no fluid: their Adami pressure is zero, and they
    are skipped). Returns the two list lengths, the window's width in cells and its cells per
    layer of constant z."""
    n = x.shape[0]
    w.kept[0] = 0  # the state of the latest time loop is sorted over (kept_state)
    gc = w.grid_cell
    grid_cells(x, grid.origin, grid.cell_size, grid.nx, grid.ny, grid.nz, gc, dim)
    i0, wnx, j0, wny, k0, wnz = fluid_window(kind, gc, grid, dim)
    wnxy = wnx * wny
    beyond = wnxy * wnz  # the last cell: the particles beyond the window
    cell_of, cell_start, fluid_start, fill, perm = w.cell_of, w.cell_start, w.fluid_start, w.fill, w.perm
    fluid_start[:beyond + 2] = 0
    for a in range(n):
        i = gc[a, 0] - i0
        j = gc[a, 1] - j0
        k = gc[a, 2] - k0 if dim == 3 else 0
        inside = 0 <= i < wnx and 0 <= j < wny and 0 <= k < wnz
        c = (k * wny + j) * wnx + i if inside else beyond
        cell_of[a] = c
        if kind[a] == FLUID:
            fluid_start[c + 1] += 1
    counting_sort(cell_of, n, beyond + 1, cell_start, fill, perm)
    most = 0
    for c in range(beyond + 1):
        if c < beyond:  # (the last cell is never walked)
            most = max(most, cell_start[c + 1] - cell_start[c])
        fluid_start[c + 1] += fluid_start[c]
    w.most_in_cell[0] = most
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
            w.fluid_list[n_fluid] = k
            n_fluid += 1
        elif kind[a] == VIRTUAL and adami:
            c = cell_of[a]
            if c == beyond or not inner_cell(c, wnx, wny, wnz, dim):
                continue  # no fluid within REACH cells (the fluid lies 2 REACH cells inside the window)
            for row in range(block_rows(dim)):
                lo, hi = block_row_of(fluid_start, c, row, wnx, wnxy, dim)
                if hi > lo:
                    w.wall_list[n_wall] = k
                    n_wall += 1
                    break
    return n_fluid, n_wall, wnx, wnxy


@jit(inline=True)
def inner_cell(c, wnx, wny, wnz, dim):
    """True if the cell ``c`` of the window is at least REACH cells from its edges along every
    axis (its block of cells lies in the window)."""
    i = c % wnx
    j = (c // wnx) % wny
    inner = REACH <= i < wnx - REACH and REACH <= j < wny - REACH
    if dim == 3:
        k = c // (wnx * wny)
        inner = inner and REACH <= k < wnz - REACH
    return inner


@jit(inline=True)
def particle_eos(rho_k, p_k, kind_k, prm, clamp, reset_walls):
    """(rho, p) of one particle at the start of an evaluation: the fluid's Tait pressure (paper
    eq. 19; zero for negative pressures where ``clamp``); for the Adami dummy particles with
    ``reset_walls``, the wall state with no fluid near (p = 0), which the wall pass then sets
    for those that have fluid near."""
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
                 free_surface, to_x, to_v, to_rho, to_e, to_p, to_m, to_x_start, to_v_start, to_rho_start, to_e_start,
                 to_acc, to_drho, to_de, to_kind, to_index, to_free_surface, to_cell, p_rho2, volume, prm, clamp,
                 reset_walls, with_rates, dim):
    """Permute the state into cell order (``to_*`` = ``src[perm]``), with the equation of state
    (paper eq. 19) of the fluid on the way, the provisional Adami wall state (p = 0, the wall
    pressure with no fluid near) and the per-particle factors p / rho^2 and m / rho of the pair
    sums. ``reset_walls`` False keeps the wall state as it is (for the fluid sums alone).
    ``with_rates`` False: the rates are not carried (an evaluation follows and sets the fluid's;
    every other particle's are zero). The source row is taken unsigned (it is never negative):
    the loads then need no negative-index wraparound."""
    for k in prange(perm.shape[0]):
        a = np.uint64(perm[k])
        store_vector(to_x, k, load(x, a, dim))
        store_vector(to_v, k, load(v, a, dim))
        store_vector(to_x_start, k, load(x_start, a, dim))
        store_vector(to_v_start, k, load(v_start, a, dim))
        # (component by component: Numba's parfor pass refuses a vector load inlined in a branch here)
        for d in range(dim):
            to_acc[k, d] = acc[a, d] if with_rates else 0.0
        to_drho[k] = drho[a] if with_rates else 0.0
        to_de[k] = de[a] if with_rates else 0.0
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


@jit()
def sort_into(src, dst, w, grid, prm, dim, reset_walls=True):
    """Sort the state ``src`` into ``dst`` by (cell, index), with the equation of state and the
    per-particle factors, but not the rates (the evaluation that follows every such sort sets
    them); returns the lengths of the fluid and wall lists and the window's strides."""
    adami = prm.wall_model == WALL_ADAMI
    clamp = prm.zero_negative_pressure != 0 and prm.fluid_pass == 0
    n_fluid, n_wall, nx, nxy = sort_by_cell(src.x, src.kind, src.index, grid, adami, w, dim)
    gather_state(w.perm, w.cell_of, src.x, src.v, src.rho, src.e, src.p, src.m, src.x_start, src.v_start,
                 src.rho_start, src.e_start, src.acc, src.drho, src.de, src.kind, src.index, src.free_surface,
                 dst.x, dst.v, dst.rho, dst.e, dst.p, dst.m, dst.x_start, dst.v_start, dst.rho_start, dst.e_start,
                 dst.acc, dst.drho, dst.de, dst.kind, dst.index, dst.free_surface, dst.cell, w.p_rho2, w.volume, prm,
                 clamp, reset_walls, False, dim)
    return n_fluid, n_wall, nx, nxy


@jit()
def sort_particles_into(own, dst, w, grid, prm, dim, reset_walls=True):
    """:func:`sort_into` from the particles' own arrays ``own`` (:class:`~.state.ParticleArrays`,
    in the index order) and the latest rates: the state at the start of a compiled call."""
    return sort_own_by(own.x, own, dst, w, grid, prm, dim, reset_walls)


@jit()
def sort_own_by(x_cells, own, dst, w, grid, prm, dim, reset_walls):
    """:func:`sort_particles_into`, the cells taken from the positions ``x_cells`` (in the
    particles' order) instead of the particles' own."""
    adami = prm.wall_model == WALL_ADAMI
    clamp = prm.zero_negative_pressure != 0 and prm.fluid_pass == 0
    n_fluid, n_wall, nx, nxy = sort_by_cell(x_cells, own.kind, w.identity, grid, adami, w, dim)
    gather_state(w.perm, w.cell_of, own.x, own.v, own.rho, own.e, own.p, own.m, own.x, own.v, own.rho, own.e, own.acc,
                 own.drho, own.de, own.kind, w.identity, own.free_surface,
                 dst.x, dst.v, dst.rho, dst.e, dst.p, dst.m, dst.x_start, dst.v_start, dst.rho_start, dst.e_start,
                 dst.acc, dst.drho, dst.de, dst.kind, dst.index, dst.free_surface, dst.cell, w.p_rho2, w.volume, prm,
                 clamp, reset_walls, True, dim)
    return n_fluid, n_wall, nx, nxy


@jit(parallel=True)
def store_state(index, s_x, s_v, s_rho, s_e, s_p, s_free_surface, s_acc, s_drho, s_de, s_div_r, s_x_build,
                x, v, rho, e, p, kind, free_surface, acc, drho, de, div_r, x_build, prm):
    """Put the sorted state back into the particles' order; the fluid pressure from the final
    density (eq. 19)."""
    for k in prange(index.shape[0]):
        a = index[k]
        for d in range(x.shape[1]):
            x[a, d] = s_x[k, d]
            v[a, d] = s_v[k, d]
            acc[a, d] = s_acc[k, d]
            x_build[a, d] = s_x_build[k, d]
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
    store_state(s.index, s.x, s.v, s.rho, s.e, s.p, s.free_surface, s.acc, s.drho, s.de, w.div_r, w.x_build,
                own.x, own.v, own.rho, own.e, own.p, own.kind, own.free_surface, own.acc, own.drho, own.de, own.div_r,
                x_build, prm)
