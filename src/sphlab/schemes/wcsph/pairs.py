"""Neighbours of the weakly compressible scheme: the walk over a block of cells, and the pair
lists with their skin (Verlet 1967).

Each fluid particle has a pair list: the particles within the support and a skin
(:data:`~.params.NEIGHBOUR_SKIN`), built with the sort and kept, with the order, until some
fluid particle has moved half the skin; each dummy wall particle with fluid near has one of its
fluid neighbours. A call (a resumed run's first one too) starts from the lists and order of the
latest build, so the sums run over the same pairs in the same order however the steps are split.
The fluid-moment and Lennard-Jones loops walk the block of cells instead
(:func:`neighbours_in_support`).
"""

from __future__ import annotations

import numba
import numpy as np

from ..._jit import jit, prange
from ...neighbours import REACH, block_row_of, block_rows
from ...vectors import dot, load, sub
from ...particles import FLUID
from .sort import refresh_state, sort_into, sort_own_by


@jit(inline=True)
def neighbours_in_support(x, a, kind, cell, cell_start, nx, nxy, support2, only_kind, skip_kind, with_self, near,
                          dim):
    """The neighbours of particle ``a`` (positions in cell order) within the support, in the
    order of the block walk, written to ``near`` (wide enough for every candidate of the block,
    see :func:`near_buffer`); returns their count. Only particles of kind ``only_kind`` (-1:
    any) and not of kind ``skip_kind`` (-1: none); the particle itself (and any particle at its
    very position) only ``with_self``.

    The candidates are filtered here with no branch that depends on the candidate, so that the
    arithmetic that follows runs over the neighbours alone and vectorises
    (:data:`sphlab._jit.VECTORISE`). The candidates are taken by an unsigned index (Numba then
    emits no negative-index wraparound per load), and the kinds are read only where a kind is
    asked for."""
    count = 0
    x_a = load(x, a, dim)
    by_kind = only_kind >= 0 or skip_kind >= 0  # (a constant where the passes call this)
    for row in range(block_rows(dim)):
        lo, hi = block_row_of(cell_start, cell[a], row, nx, nxy, dim)
        for b in range(np.uint64(lo), np.uint64(hi)):
            r_ab = sub(x_a, load(x, b, dim))
            r2 = dot(r_ab, r_ab)
            keep = (r2 < support2) & ((r2 != 0.0) | with_self)
            if by_kind:
                keep = keep & ((only_kind < 0) | (kind[b] == only_kind)) & (kind[b] != skip_kind)
            near[count] = b
            count += 1 if keep else 0
    return count


@jit(inline=True)
def near_buffer(near, most_in_cell, n, dim):
    """One row per thread for :func:`neighbours_in_support` and :func:`listed_in_support` (row
    ``numba.get_thread_id()``), each wide enough for every candidate of a block of cells (at most
    (2 REACH + 1)^dim times the fullest cell, at most the ``n`` particles): ``near`` (the work
    array, reused call after call: no allocation per particle) when it is, else a wider one for
    this call."""
    need = min((2 * REACH + 1) ** dim * most_in_cell[0], n)
    if need <= near.shape[1]:
        return near
    return np.empty((near.shape[0], need), near.dtype)


@jit(inline=True)
def list_pairs(x, a, kind, cell, cell_start, nx, nxy, r2_list, only_kind, skip_kind, near, dim):
    """The pair list of particle ``a``: the particles within ``sqrt(r2_list)`` of it (not itself;
    only of kind ``only_kind`` and not of kind ``skip_kind``; -1: any, none), in the order of the
    block walk, written to ``near`` (a row as wide as :func:`near_buffer` makes it); returns their
    count. Each candidate is written at the place the count has reached, and the count moves past
    the kept ones: no branch on the candidate (one taken for about one candidate in three is often
    mispredicted)."""
    count = 0
    x_a = load(x, a, dim)
    self_b = np.uint64(a)
    for row in range(block_rows(dim)):
        lo, hi = block_row_of(cell_start, cell[a], row, nx, nxy, dim)
        for b in range(np.uint64(lo), np.uint64(hi)):
            r_ab = sub(x_a, load(x, b, dim))
            keep = (dot(r_ab, r_ab) < r2_list) & (b != self_b)
            if only_kind >= 0:
                keep = keep & (kind[b] == only_kind)
            if skip_kind >= 0:
                keep = keep & (kind[b] != skip_kind)
            near[count] = b
            count += 1 if keep else 0
    return count


@jit(parallel=True)
def fill_pairs(x, kind, cell, cell_start, nx, nxy, r2_list, only_kind, skip_kind, members, n_members, first, base,
               room, pair_start, pair_end, pairs, near, dim):
    """The pair list of each particle ``members[i]`` in its room of ``room`` entries,
    ``pairs[base + i room:]``: its entries ``pairs[pair_start[first + i]:pair_end[first + i]]``,
    written in the thread's row of ``near`` first, then copied, never beyond the room. A list
    longer than its room is cut to it, and its ``pair_end`` still says its whole length
    (:func:`build_pairs` then makes the rooms wider and fills them again)."""
    for i in prange(n_members):
        thread = numba.get_thread_id()
        count = list_pairs(x, members[i], kind, cell, cell_start, nx, nxy, r2_list, only_kind, skip_kind,
                           near[thread], dim)
        k0 = base + i * room
        pair_start[first + i] = k0
        pair_end[first + i] = k0 + count
        for k in range(min(count, room)):
            pairs[k0 + k] = near[thread, k]


@jit()
def longest_list(pair_start, pair_end, first, n_members):
    """The length of the longest of the pair lists ``first`` .. ``first + n_members - 1``."""
    longest = 0
    for i in range(first, first + n_members):
        longest = max(longest, pair_end[i] - pair_start[i])
    return longest


@jit()
def fill_rooms(x, kind, cell, cell_start, nx, nxy, r2_list, only_kind, skip_kind, members, n_members, first, base,
               w, group, pairs, near, dim):
    """:func:`fill_pairs` into rooms of ``w.list_room[group]`` entries from ``pairs[base]`` on,
    made wider (1/8 and 8 entries more than the longest list) and filled again until every list
    fits. Returns ``pairs``, or a longer array (with ``pairs[:base]``) where the rooms need more."""
    while True:
        room = w.list_room[group]
        need = base + n_members * room
        if need > pairs.shape[0]:
            wider = np.empty(need + need // 8, pairs.dtype)
            wider[:base] = pairs[:base]  # (the lists of the group before)
            pairs = wider
        fill_pairs(x, kind, cell, cell_start, nx, nxy, r2_list, only_kind, skip_kind, members, n_members, first, base,
                   room, w.pair_start, w.pair_end, pairs, near, dim)
        longest = longest_list(w.pair_start, w.pair_end, first, n_members)
        if longest <= room:
            return pairs
        w.list_room[group] = longest + longest // 8 + 8


@jit()
def build_pairs(x, kind, cell, cell_start, nx, nxy, prm, skip_kind, fluid_list, n_fluid, wall_list, n_wall, w, pairs,
                dim):
    """The pair lists of the sorted state (positions ``x``), every particle within (1 + skin)
    support radii: of each fluid particle ``fluid_list[i]`` (not of kind ``skip_kind``), at
    ``w.pair_start[i]:w.pair_end[i]``; then of each dummy wall particle ``wall_list[j]`` (its
    fluid neighbours only: the wall pass sums over them), at ``n_fluid + j``. Returns ``pairs``,
    or a longer array where it is too short for them. ``w``: the work arrays (the lists' starts,
    ends and rooms, the rows of :func:`near_buffer`). (The one pair-list builder.)

    Each list has a room of its own, as wide for every fluid particle (and for every wall
    particle), that the longest list of the latest build fitted in: one walk over the block of
    cells fills them, with no count of the lists first (a second walk where a list has grown past
    its room)."""
    radius = prm.support_radius * (1.0 + prm.skin)
    r2_list = radius * radius
    near = near_buffer(w.near, w.most_in_cell, x.shape[0], dim)
    pairs = fill_rooms(x, kind, cell, cell_start, nx, nxy, r2_list, -1, skip_kind, fluid_list, n_fluid, 0, 0, w, 0,
                       pairs, near, dim)
    pairs = fill_rooms(x, kind, cell, cell_start, nx, nxy, r2_list, FLUID, -1, wall_list, n_wall, n_fluid,
                       n_fluid * w.list_room[0], w, 1, pairs, near, dim)
    return pairs


@jit(inline=True)
def listed_in_support(x, a, pairs, lo, hi, support2, near, near_r2, dim):
    """The entries of the pair list ``pairs[lo:hi]`` of particle ``a`` within the support (not at
    its very position), in the list's order, written to ``near``; returns their count. The list
    holds every candidate of the block walk that can come within the support before the lists are
    built again, in the walk's order, so these are the neighbours :func:`neighbours_in_support`
    would give, in its order.

    Two loops: the squared distances into ``near_r2`` (a row as wide as ``near``), a loop whose
    stores do not depend on the entries, so that it vectorises; then the entries within the
    support picked out, with no branch that depends on the entry."""
    x_a = load(x, a, dim)
    for k in range(lo, hi):
        r_ab = sub(x_a, load(x, np.uint64(pairs[k]), dim))
        near_r2[k - lo] = dot(r_ab, r_ab)
    count = 0
    for k in range(lo, hi):
        r2 = near_r2[k - lo]
        near[count] = np.uint64(pairs[k])
        count += 1 if (r2 < support2) & (r2 != 0.0) else 0
    return count


@jit()
def moved_past_skin(x, x_build, fluid_list, n_fluid, prm, dim):
    """True once some fluid particle is more than half the skin away from where the pair lists
    were built: a pair within the support may then be missing from them (with a zero skin: once
    any fluid particle has moved)."""
    limit = 0.5 * prm.skin * prm.support_radius
    limit2 = limit * limit
    for i in range(n_fluid):
        a = fluid_list[i]
        d = sub(load(x, a, dim), load(x_build, a, dim))
        if dot(d, d) > limit2:
            return True
    return False


@jit(parallel=True)
def kept_state(own, s, w, x_build, dim):
    """True if the sorted state ``s``, the work arrays ``w`` and the pair lists that the latest
    time loop left are still those of the particles' arrays ``own`` and ``x_build``: no sort since
    (``w.kept``), and every value a sort would take from ``own`` is the one stored from ``s`` (a
    change made between the calls, a restored state among them, fails this). A call then
    continues from them as they are: the same state, order and lists that :func:`sort_as_built`
    would make again, without its sort and its build. (The particles that differ are counted, a
    sum in any order, so the test runs in parallel.)"""
    if w.kept[0] == 0:
        return False
    differ = 0
    for k in prange(s.index.shape[0]):
        a = s.index[k]
        same = own.rho[a] == s.rho[k] and own.e[a] == s.e[k] and own.m[a] == s.m[k] and own.kind[a] == s.kind[k]
        same &= own.drho[a] == s.drho[k] and own.de[a] == s.de[k] and own.free_surface[a] == s.free_surface[k]
        same &= own.kind[a] == FLUID or own.p[a] == s.p[k]  # (a sort takes the fluid's p from its rho)
        for d in range(dim):
            same &= own.x[a, d] == s.x[k, d] and own.v[a, d] == s.v[k, d] and own.acc[a, d] == s.acc[k, d]
            same &= x_build[a, d] == w.x_build[k, d]
        differ += 0 if same else 1
    return differ == 0


@jit()
def sort_as_built(own, dst, w, grid, prm, x_build, skip_kind, pairs, dim):
    """The state at the start of a compiled call: the particles' own arrays ``own`` sorted into
    ``dst`` in the cell order of the latest build of the pair lists, whose positions ``x_build``
    (in the particles' order) the call is given, and the pair lists built again from them. The
    lists and the order are then those that the run had at this step, however its steps were
    split between calls or resumed (a sort by the current positions would give others, and other
    last bits of the sums). Returns the list lengths, the window's strides and ``pairs``."""
    n_fluid, n_wall, nx, nxy = sort_own_by(x_build, own, dst, w, grid, prm, dim, True)
    for k in range(w.perm.shape[0]):
        a = w.perm[k]
        for d in range(dim):
            w.x_build[k, d] = x_build[a, d]
    pairs = build_pairs(w.x_build, dst.kind, dst.cell, w.cell_start, nx, nxy, prm, skip_kind, w.fluid_list, n_fluid,
                        w.wall_list, n_wall, w, pairs, dim)
    return n_fluid, n_wall, nx, nxy, pairs


@jit()
def ready_to_evaluate(s, s2, w, grid, prm, skip_kind, pairs, n_fluid, n_wall, nx, nxy, dim):
    """Before every evaluation of a call: where some fluid particle has moved past half the skin
    since the pair lists were built (:func:`moved_past_skin`), the sort into ``s2`` and new lists
    at the current positions; otherwise the state stays in its order and only gets its equation of
    state (:func:`~.sort.refresh_state`). Returns (the sorted state, the other buffer, the list
    lengths, the window's strides, ``pairs``, 1 if the lists were built again)."""
    if moved_past_skin(s.x, w.x_build, w.fluid_list, n_fluid, prm, dim):
        n_fluid, n_wall, nx, nxy = sort_into(s, s2, w, grid, prm, dim)
        s, s2 = s2, s
        w.x_build[:, :] = s.x
        pairs = build_pairs(s.x, s.kind, s.cell, w.cell_start, nx, nxy, prm, skip_kind, w.fluid_list, n_fluid,
                            w.wall_list, n_wall, w, pairs, dim)
        return s, s2, n_fluid, n_wall, nx, nxy, pairs, 1
    clamp = prm.zero_negative_pressure != 0 and prm.fluid_pass == 0
    refresh_state(s.rho, s.p, s.m, s.kind, w.p_rho2, w.volume, prm, clamp)
    return s, s2, n_fluid, n_wall, nx, nxy, pairs, 0
