"""The passes of one rate evaluation of the weakly compressible scheme, in gather form (each
particle sums over its neighbours and writes only its own values), in 2 or 3 dimensions:

1. the wall pressure of the dummy particles that have fluid near (Adami et al. 2012);
2. where CSPM or the free surface need them, the fluid sums: the free-surface indicator, the
   CSPM moments (Chen et al. 1999), and their use;
3. the rates: continuity (paper eq. 3) with optional density diffusion, momentum (eq. 4) with
   the pressure term, Monaghan's artificial viscosity (eq. 8), laminar viscosity (Morris 1997),
   gravity and repulsive wall forces, and the energy equation (eq. 5). The optional terms a case
   does not use are compiled out (:func:`~.params.terms_of`).

``kernel``, ``terms`` and ``dim`` are compile-time constants (``numba.literally``).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import literally

from ..._jit import jit, prange
from ...boundaries import adami_wall_pressure, lennard_jones_ab, plane_distance
from ...kernels import kernel_dwdr, kernel_w
from ...particles import FLUID, WALL
from ...physics.continuity import continuity_ab, density_diffusion_ab
from ...physics.correction import cspm_moment_ab, invert_moments
from ...physics.energy import energy_rate_ab, inv_r2_eta2
from ...physics.eos import tait_density, tait_pressure
from ...physics.free_surface import div_r_ab
from ...physics.momentum import cspm_pressure_acceleration, momentum_ab
from ...physics.viscosity import monaghan_pi_ab, morris_viscosity_ab
from ...vectors import add, dot, load, load_matrix, scale, store, sub, zero_matrix, zeros
from .pairs import listed_in_support, near_buffer, neighbours_in_support
from .params import TERM_CSPM, TERM_DENSITY_DIFFUSION, TERM_LENNARD_JONES, TERM_VISCOSITY, gravity


@jit(parallel=True, vectorise=True)
def wall_pressure_pass(x, rho, p, m, kernel, prm, wall_list, n_wall, n_fluid, pair_start, pair_end, pairs, p_rho2,
                       volume, near, near_r2, dim):
    """Pressure and density of the dummy wall particles that have fluid near (Adami, Hu & Adams
    2012, eq. 27, and the Tait equation solved for rho): a gather over fluid neighbours only (the
    wall particle's pair list, :func:`~.pairs.build_pairs`), so each wall particle can write its
    own values at once."""
    literally(kernel)
    literally(dim)
    h = prm.h
    support2 = prm.support_radius * prm.support_radius
    g = gravity(prm, dim)
    for i in prange(n_wall):
        a = wall_list[i]
        x_a = load(x, a, dim)
        row = near[numba.get_thread_id()]
        count = listed_in_support(x, a, pairs, np.uint64(pair_start[n_fluid + i]),
                                  np.uint64(pair_end[n_fluid + i]), support2, row,
                                  near_r2[numba.get_thread_id()], dim)
        sum_w = 0.0
        sum_pw = 0.0
        sum_rgw = 0.0
        for k in range(count):
            b = row[k]
            r_ab = sub(x_a, load(x, b, dim))
            wab = kernel_w(kernel, np.sqrt(dot(r_ab, r_ab)), h, dim)
            sum_w += wab
            sum_pw += p[b] * wab
            sum_rgw += rho[b] * dot(g, r_ab) * wab
        p_a = adami_wall_pressure(sum_pw, sum_rgw, sum_w)
        rho_a = tait_density(p_a, prm.rho0, prm.b, prm.gamma)
        p[a] = p_a
        rho[a] = rho_a
        p_rho2[a] = p_a / (rho_a * rho_a)
        volume[a] = m[a] / rho_a


@jit(parallel=True, vectorise=True)
def fluid_moments_pass(x, volume, m, kind, cell, cell_start, nx, nxy, kernel, prm, fluid_list, n_fluid,
                       div_r, shepard, rho_cspm, cspm_inv, near, dim):
    """Sums over the SPH neighbours of each fluid particle (itself included): the free-surface
    indicator div r = sum_b V_b (x_b - x_a) . grad_w_ab (Lee et al. 2008), the Shepard sum, the
    CSPM density and the inverse CSPM moment matrix (Chen, Beraun & Carney 1999)."""
    literally(kernel)
    literally(dim)
    h = prm.h
    support2 = prm.support_radius * prm.support_radius
    for i in prange(n_fluid):
        a = fluid_list[i]
        x_a = load(x, a, dim)
        row = near[numba.get_thread_id()]
        count = neighbours_in_support(x, a, kind, cell, cell_start, nx, nxy, support2, -1, WALL, True, row, dim)
        sum_w = 0.0
        sum_mw = 0.0
        div = 0.0
        moments = zero_matrix(dim)
        for k in range(count):
            b = row[k]
            r_ab = sub(x_a, load(x, b, dim))
            r = np.sqrt(dot(r_ab, r_ab))
            wab = kernel_w(kernel, r, h, dim)
            vb = volume[b]  # m_b / rho_b, made by the sort (and the wall pass) with rho_b
            grad_w = scale(kernel_dwdr(kernel, r, h, dim) / max(r, 1e-12 * h), r_ab)
            div += div_r_ab(vb, r_ab, grad_w)  # Lee et al. (2008)
            sum_w += vb * wab  # Shepard sum
            sum_mw += m[b] * wab  # CSPM density numerator (Chen et al. 1999, eq. 12)
            moments = add(moments, cspm_moment_ab(vb, grad_w, r_ab))
        div_r[a] = div
        shepard[a] = sum_w
        rho_cspm[a] = sum_mw / sum_w
        inverse = invert_moments(moments)
        for j in range(dim * dim):
            cspm_inv[a, j] = inverse[j]


@jit(inline=True)
def near_planes(x, a, planes, distance, dim):
    """True if particle a is closer than ``distance`` to a collision plane."""
    for k in range(planes.shape[0]):
        d, _ = plane_distance(load(x, a, dim), planes, k, dim)
        if d < distance:
            return True
    return False


@jit(inline=True)
def is_free_surface(x, a, div_r, planes, prm, dim):
    """Particle a (fluid) is at the free surface: its position divergence ``div_r`` is below the
    threshold (Lee et al. 2008), and it is not within a support radius of a collision plane,
    whose wall truncates its kernel, not the surface."""
    return div_r < prm.free_surface_threshold and not near_planes(x, a, planes, prm.support_radius, dim)


@jit(parallel=True)
def apply_fluid_moments(x, rho, rho_start, p, m, free_surface, div_r, rho_cspm, planes, prm, fluid_list, n_fluid,
                        p_rho2, volume, dim):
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
        fs = is_free_surface(x, a, div_r[a], planes, prm, dim)
        free_surface[a] = 1 if fs else 0
        if fs and prm.free_surface_zero_pressure:
            p[a] = 0.0
        if prm.zero_negative_pressure:
            p[a] = max(p[a], 0.0)
        p_rho2[a] = p[a] / (rho[a] * rho[a])
        volume[a] = m[a] / rho[a]


@jit(parallel=True)
def free_surface_of(x, kind, index, div_r, planes, prm, free_surface_out, div_r_out, dim):
    """The free-surface flags of the sorted state (:func:`is_free_surface`) and div r itself,
    written in the particles' order (``index``); zero for the other particles."""
    for k in prange(x.shape[0]):
        a = index[k]
        fluid = kind[k] == FLUID
        div_r_out[a] = div_r[k] if fluid else 0.0
        fs = fluid and is_free_surface(x, k, div_r[k], planes, prm, dim)
        free_surface_out[a] = 1 if fs else 0


@jit(inline=True)
def rate_sums(pairs, lo, hi, a, x, v, rho, p, m, kind, p_rho2, volume, kernel, terms, prm, hydro_factor, acc_a,
              use_cspm, dim):
    """The sums of :func:`rates_pass` over the pair list ``pairs[lo:hi]`` of fluid particle ``a``:
    continuity (eq. 3) with the optional density diffusion, momentum (eq. 4: pressure, or with
    ``use_cspm`` the CSPM pressure sums q_a = sum_b V_b (p_b - p_a) grad_w_ab; Monaghan's
    artificial viscosity, eq. 8; Morris's laminar viscosity) added to ``acc_a``, energy
    (eq. 5). Returns (drho, de, acc_a, q_a).

    The list holds the particles within the support and its skin: the pairs beyond the support
    add exactly zero (each term has a factor grad_w_ab, and every kernel's dW/dr is zero there), so
    the loop has no branch and vectorises (:data:`sphlab._jit.VECTORISE`). r^2 is floored at
    1e-300 so that two particles at the same place add zero too (dW/dr / r is then 0, not 0/0)."""
    h = prm.h
    g = gravity(prm, dim)
    x_a = load(x, a, dim)
    v_a = load(v, a, dim)
    rho_a = rho[a]
    p_a = p[a]
    pr_a = p_rho2[a]
    drho_a = 0.0
    de_a = 0.0
    q_a = zeros(dim)
    for k in range(lo, hi):
        b = np.uint64(pairs[k])
        r_ab = sub(x_a, load(x, b, dim))
        r2 = max(dot(r_ab, r_ab), 1e-300)
        r = np.sqrt(r2)
        grad_w = scale(kernel_dwdr(kernel, r, h, dim) / r, r_ab)
        v_ab = sub(v_a, load(v, b, dim))
        m_b = m[b]
        rho_b = rho[b]
        v_dot_gw = dot(v_ab, grad_w)
        inv_eta = inv_r2_eta2(r2, h)
        drho_a += continuity_ab(m_b, v_dot_gw)  # eq. (3)
        if (terms & TERM_DENSITY_DIFFUSION) != 0:
            hydro = hydro_factor * dot(g, r_ab)
            fluid_b = 1.0 if kind[b] == FLUID else 0.0  # between fluid particles only
            drho_a += fluid_b * density_diffusion_ab(rho_a, rho_b, volume[b], dot(r_ab, grad_w), inv_eta,
                                                     hydro, prm.delta, h, prm.c0)
        pi_ab = monaghan_pi_ab(dot(v_ab, r_ab), inv_eta, h, prm.c0, 0.5 * (rho_a + rho_b),
                               prm.alpha, prm.beta)  # eq. (8)
        s_ab, q_ab = momentum_ab(m_b, pr_a, p_rho2[b], pi_ab, use_cspm, volume[b], p_a, p[b])  # eq. (4)
        acc_a = sub(acc_a, scale(s_ab, grad_w))
        if use_cspm:
            q_a = add(q_a, scale(q_ab, grad_w))
        if (terms & TERM_VISCOSITY) != 0:
            k_visc = morris_viscosity_ab(m_b, prm.mu, prm.mu, rho_a, rho_b, dot(r_ab, grad_w), inv_eta)
            acc_a = add(acc_a, scale(k_visc, v_ab))
        de_a += energy_rate_ab(m_b, pr_a, p_rho2[b], pi_ab, v_dot_gw)  # eq. (5)
    return drho_a, de_a, acc_a, q_a


@jit(inline=True)
def particle_sums(listed, lo, hi, a, x, v, rho, p, m, kind, p_rho2, volume, kernel, terms, prm, hydro_factor, acc_a,
                  use_cspm, cspm_inv, dim):
    """The sums of :func:`rate_sums` over ``listed[lo:hi]``, and with ``use_cspm`` the CSPM pressure
    gradient (eq. 4) added to the acceleration. Returns (drho, de, acc_a)."""
    # two copies of the pair loop, each with its CSPM choice fixed, so that each vectorises
    # (a loop with the choice inside it is slower even where no particle uses CSPM)
    if use_cspm:
        drho_a, de_a, acc_a, q_a = rate_sums(listed, lo, hi, a, x, v, rho, p, m, kind, p_rho2, volume, kernel,
                                             terms, prm, hydro_factor, acc_a, True, dim)
        acc_a = add(acc_a, cspm_pressure_acceleration(load_matrix(cspm_inv, a, dim), q_a, rho[a]))
    else:
        drho_a, de_a, acc_a, q_a = rate_sums(listed, lo, hi, a, x, v, rho, p, m, kind, p_rho2, volume, kernel,
                                             terms, prm, hydro_factor, acc_a, False, dim)
    return drho_a, de_a, acc_a


RATES_CHUNK = 64
"""Fluid particles per call of :func:`fluid_rates_of` in :func:`rates_pass`: the call's cost
(its arrays passed one by one) is then shared by many particles."""


@jit(vectorise=True)
def fluid_rates_of(first, last, x, v, rho, p, m, kind, cell, cell_start, nx, nxy, kernel, terms, prm, shepard,
                   cspm_inv, p_rho2, volume, drho, acc, de, fluid_list, near, near_r2, pair_start, pair_end, pairs,
                   dim):
    """The rates of fluid particles ``fluid_list[first:last]`` (see :func:`rates_pass`), each
    written to its own rows of ``drho``, ``acc`` and ``de``. (A function of its own, called for
    a chunk of particles: the parallel loop then holds no vector, which Numba's parfor pass
    cannot follow through the branches.)"""
    for i in range(first, last):
        fluid_particle_rates(i, x, v, rho, p, m, kind, cell, cell_start, nx, nxy, kernel, terms, prm, shepard,
                             cspm_inv, p_rho2, volume, drho, acc, de, fluid_list, near, near_r2, pair_start, pair_end,
                             pairs, dim)


@jit(inline=True)
def fluid_particle_rates(i, x, v, rho, p, m, kind, cell, cell_start, nx, nxy, kernel, terms, prm, shepard, cspm_inv,
                         p_rho2, volume, drho, acc, de, fluid_list, near, near_r2, pair_start, pair_end, pairs, dim):
    """The rates of fluid particle ``fluid_list[i]`` (see :func:`rates_pass`)."""
    support2 = prm.support_radius * prm.support_radius
    hydro_factor = prm.rho0 / (prm.c0 * prm.c0) if prm.delta_form == 2 else 0.0
    a = fluid_list[i]
    x_a = load(x, a, dim)
    use_cspm = (terms & TERM_CSPM) != 0 and shepard[a] < prm.cspm_threshold
    acc_a = zeros(dim)
    if (terms & TERM_LENNARD_JONES) != 0:  # Liu & Liu (2003), eq. 4.93
        count = neighbours_in_support(x, a, kind, cell, cell_start, nx, nxy, support2, WALL, -1, False, near, dim)
        for k in range(count):
            r_ab = sub(x_a, load(x, near[k], dim))
            acc_a = add(acc_a, scale(lennard_jones_ab(np.sqrt(dot(r_ab, r_ab)), prm.lj_d, prm.lj_r0), r_ab))
    lo = np.uint64(pair_start[i])
    hi = np.uint64(pair_end[i])
    if dim == 3:
        # a 3D list holds 1.15^3 = 1.5 times the pairs of the support (2D: 1.15^2): the sums run
        # over the pairs within it, filtered first. 2D sums over the whole list: filtering would
        # change which pairs share a vector lane, and so the last bits of every 2D run
        count = listed_in_support(x, a, pairs, lo, hi, support2, near, near_r2, dim)
        drho_a, de_a, acc_a = particle_sums(near, np.uint64(0), np.uint64(count), a, x, v, rho, p, m, kind, p_rho2,
                                            volume, kernel, terms, prm, hydro_factor, acc_a, use_cspm, cspm_inv, dim)
    else:
        drho_a, de_a, acc_a = particle_sums(pairs, lo, hi, a, x, v, rho, p, m, kind, p_rho2, volume, kernel, terms,
                                            prm, hydro_factor, acc_a, use_cspm, cspm_inv, dim)
    acc_a = add(acc_a, gravity(prm, dim))  # gravity, eq. (4)
    drho[a] = drho_a
    store(acc, a, acc_a)
    de[a] = de_a


@jit(parallel=True)
def rates_pass(x, v, rho, p, m, kind, cell, cell_start, nx, nxy, kernel, terms, prm, shepard, cspm_inv, p_rho2,
               volume, drho, acc, de, fluid_list, n_fluid, near, near_r2, pair_start, pair_end, pairs, dim):
    """Continuity (eq. 3), momentum (eq. 4) and energy (eq. 5) rates of the fluid particles, over
    their pair lists (:func:`~.pairs.build_pairs`).

    The repulsive force of the WALL particles (Lennard-Jones) is summed over the neighbours of
    the block of cells (the pair lists leave those particles out); the sums over the pair lists
    vectorise."""
    literally(kernel)
    literally(terms)
    literally(dim)
    for chunk in prange((n_fluid + RATES_CHUNK - 1) // RATES_CHUNK):
        first = chunk * RATES_CHUNK
        fluid_rates_of(first, min(first + RATES_CHUNK, n_fluid), x, v, rho, p, m, kind, cell, cell_start, nx, nxy,
                       kernel, terms, prm, shepard, cspm_inv, p_rho2, volume, drho, acc, de, fluid_list,
                       near[numba.get_thread_id()], near_r2[numba.get_thread_id()], pair_start, pair_end, pairs,
                       dim)


@jit()
def evaluate(s, w, n_fluid, n_wall, nx, nxy, kernel, terms, prm, planes, pairs, dim):
    """One rate evaluation of the sorted state ``s`` (its pair lists ``w.pair_start``,
    ``w.pair_end``, ``pairs`` built): the dummy-wall pressure, the fluid sums where CSPM or the
    free surface need them, then the rates."""
    literally(kernel)
    literally(terms)
    literally(dim)
    near = near_buffer(w.near, w.most_in_cell, s.x.shape[0], dim)
    near_r2 = near_buffer(w.near_r2, w.most_in_cell, s.x.shape[0], dim)
    if n_wall > 0:
        wall_pressure_pass(s.x, s.rho, s.p, s.m, kernel, prm, w.wall_list, n_wall, n_fluid, w.pair_start, w.pair_end,
                           pairs, w.p_rho2, w.volume, near, near_r2, dim)
    if prm.fluid_pass:
        fluid_moments_pass(s.x, w.volume, s.m, s.kind, s.cell, w.cell_start, nx, nxy, kernel, prm, w.fluid_list,
                           n_fluid, w.div_r, w.shepard, w.rho_cspm, w.cspm_inv, near, dim)
        apply_fluid_moments(s.x, s.rho, s.rho_start, s.p, s.m, s.free_surface, w.div_r, w.rho_cspm, planes, prm,
                            w.fluid_list, n_fluid, w.p_rho2, w.volume, dim)
    rates_pass(s.x, s.v, s.rho, s.p, s.m, s.kind, s.cell, w.cell_start, nx, nxy, kernel, terms, prm, w.shepard,
               w.cspm_inv, w.p_rho2, w.volume, s.drho, s.acc, s.de, w.fluid_list, n_fluid, near, near_r2, w.pair_start,
               w.pair_end, pairs, dim)
