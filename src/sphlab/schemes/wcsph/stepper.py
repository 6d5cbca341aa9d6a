"""The stepping loop of the weakly compressible scheme: one compiled call advances the particles
by many steps, each made of the named steps of its integrator (:mod:`sphlab.integrators`) around
the rate evaluations (:func:`~.passes.evaluate`).

The integrator is the integer code ``prm.integrator`` (:data:`sphlab.integrators.INTEGRATORS`),
the one place where a name becomes a number; ``kernel``, ``terms`` and ``dim`` are compile-time
constants.
"""

from __future__ import annotations

import numpy as np
from numba import literally

from ..._jit import jit
from ...boundaries import reflect_off_planes
from ...integrators import (EULER, PREDICTOR_CORRECTOR, SYMPLECTIC_EULER, forward_euler_step, midpoint_corrector,
                            midpoint_predictor, stable_step, symplectic_euler_step)
from ...particles import FLUID, WALL
from .pairs import build_pairs, kept_state, near_buffer, ready_to_evaluate, sort_as_built
from .params import TERM_LENNARD_JONES
from .passes import evaluate, fluid_moments_pass, free_surface_of
from .sort import refresh_state, sort_particles_into, store


@jit()
def free_surface_now(own, s, w, grid, kernel, prm, planes, dim):
    """No step: the free-surface indicator and flags of the particles ``own`` as they are,
    written to ``own.div_r`` and ``own.free_surface`` (a snapshot's fields)."""
    n_fluid, _, nx, nxy = sort_particles_into(own, s, w, grid, prm, dim, False)
    near = near_buffer(w.near, w.most_in_cell, s.x.shape[0], dim)
    fluid_moments_pass(s.x, w.volume, s.m, s.kind, s.cell, w.cell_start, nx, nxy, kernel, prm, w.fluid_list,
                       n_fluid, w.div_r, w.shepard, w.rho_cspm, w.cspm_inv, near, dim)
    free_surface_of(s.x, s.kind, s.index, w.div_r, planes, prm, own.free_surface, own.div_r, dim)


@jit()
def advance_fluid(own, grid, kernel, terms, dim, prm, s, s2, w, planes, span, x_build, pairs):
    """Advance the particles ``own`` (:class:`~.state.ParticleArrays`) by the steps ``span`` asks
    for (:class:`~.params.Span`); returns (steps, t, last dt, min dt, the pair lists' array, the
    builds of the pair lists, the call's first included). ``s``, ``s2``: the sorted state and the
    buffer it is sorted into; ``w``: the work arrays; ``planes``: the collision planes;
    ``x_build``: the positions of the latest build of the pair lists (in the particles' order,
    updated on return); ``pairs``: room for the lists.

    The predictor-corrector's predictor reuses the rates of the previous step's evaluation, which
    ``span.rates_ready`` says exist in ``own.acc`` (else its first step starts with an evaluation).
    Before every evaluation the pair lists are built again, with a sort by cell, where a particle
    has moved past half their skin (:func:`~.pairs.ready_to_evaluate`).
    """
    literally(kernel)
    literally(terms)
    literally(dim)
    steps = 0
    builds = 0
    t = span.t0
    t_stop = span.t_stop
    max_steps = span.max_steps
    dt = span.dt_fixed
    dt_min = np.inf
    if span.moments_only:
        free_surface_now(own, s, w, grid, kernel, prm, planes, dim)
        return steps, t, dt, dt_min, pairs, builds, False
    skip_kind = WALL if (terms & TERM_LENNARD_JONES) != 0 else -1  # (their force is not summed over the lists)
    if kept_state(own, s, w, x_build, dim):  # the state the latest call left, sorted and listed
        n_fluid, n_wall, nx, nxy = w.kept[1], w.kept[2], w.kept[3], w.kept[4]
        # what the sort would do on the way: the equation of state and the provisional wall state
        # (a call that takes no step then stores what it stores after a sort)
        refresh_state(s.rho, s.p, s.m, s.kind, w.p_rho2, w.volume, prm,
                      prm.zero_negative_pressure != 0 and prm.fluid_pass == 0)
    else:
        n_fluid, n_wall, nx, nxy, pairs = sort_as_built(own, s, w, grid, prm, x_build, skip_kind, pairs, dim)
        builds = 1
    swapped = False  # s is the other buffer of the two at the end
    integrator = prm.integrator
    if integrator == PREDICTOR_CORRECTOR and not span.rates_ready and steps < max_steps and t_stop - t > 1e-12:
        s, s2, n_fluid, n_wall, nx, nxy, pairs, built = ready_to_evaluate(s, s2, w, grid, prm, skip_kind, pairs,
                                                                          n_fluid, n_wall, nx, nxy, dim)
        builds += built
        swapped ^= built == 1
        evaluate(s, w, n_fluid, n_wall, nx, nxy, kernel, terms, prm, planes, pairs, dim)  # rates at the initial state
    while steps < max_steps and t_stop - t > 1e-12 and span.t_reach - t > 1e-12:
        if integrator != PREDICTOR_CORRECTOR:  # the rates of the state at the start of the step
            s, s2, n_fluid, n_wall, nx, nxy, pairs, built = ready_to_evaluate(s, s2, w, grid, prm, skip_kind, pairs,
                                                                              n_fluid, n_wall, nx, nxy, dim)
            builds += built
            swapped ^= built == 1
            evaluate(s, w, n_fluid, n_wall, nx, nxy, kernel, terms, prm, planes, pairs, dim)
        if span.dt_fixed <= 0.0:
            dt = stable_step(s.v, s.acc, s.kind, prm, prm.mu, dim)
        dt = min(dt, t_stop - t)
        dt_min = min(dt_min, dt)
        if integrator == EULER:
            forward_euler_step(s, w.fluid_list, n_fluid, dt, dim)
        elif integrator == SYMPLECTIC_EULER:
            symplectic_euler_step(s, w.fluid_list, n_fluid, dt, dim)
        else:  # "symplectic", "predictor_corrector": predictor to t + dt/2, rates there, corrector
            midpoint_predictor(s, w.fluid_list, n_fluid, dt, dim)
            if planes.shape[0] > 0:
                reflect_off_planes(s.x, s.v, s.kind, planes, prm.restitution, dim)
            s, s2, n_fluid, n_wall, nx, nxy, pairs, built = ready_to_evaluate(s, s2, w, grid, prm, skip_kind, pairs,
                                                                              n_fluid, n_wall, nx, nxy, dim)
            builds += built
            swapped ^= built == 1
            evaluate(s, w, n_fluid, n_wall, nx, nxy, kernel, terms, prm, planes, pairs, dim)
            midpoint_corrector(s, w.fluid_list, n_fluid, dt, dim)
        if planes.shape[0] > 0:
            reflect_off_planes(s.x, s.v, s.kind, planes, prm.restitution, dim)
        steps += 1
        t += dt  # the same sequence of additions however the steps are split between calls
    store(s, w, own, prm, x_build)
    w.kept[0] = 1  # (kept_state)
    w.kept[1] = n_fluid
    w.kept[2] = n_wall
    w.kept[3] = nx
    w.kept[4] = nxy
    return steps, t, dt, dt_min, pairs, builds, swapped


@jit()
def evaluate_once(own, grid, kernel, terms, dim, prm, s, w, planes, shepard_out, rho_cspm_out, cspm_inv_out, moments,
                  pairs):
    """One rate evaluation at the particles' state ``own``, results in the particles' order (for
    tests and the free-surface flags of snapshots). ``moments``: only the fluid sums (div r, CSPM).
    Returns the pair lists' array (``pairs``, or a longer one)."""
    literally(kernel)
    literally(terms)
    literally(dim)
    n_fluid, n_wall, nx, nxy = sort_particles_into(own, s, w, grid, prm, dim, not moments)
    if moments:
        near = near_buffer(w.near, w.most_in_cell, s.x.shape[0], dim)
        fluid_moments_pass(s.x, w.volume, s.m, s.kind, s.cell, w.cell_start, nx, nxy, kernel, prm, w.fluid_list,
                           n_fluid, w.div_r, w.shepard, w.rho_cspm, w.cspm_inv, near, dim)
    else:
        skip_kind = WALL if (terms & TERM_LENNARD_JONES) != 0 else -1
        pairs = build_pairs(s.x, s.kind, s.cell, w.cell_start, nx, nxy, prm, skip_kind, w.fluid_list, n_fluid,
                            w.wall_list, n_wall, w, pairs, dim)
        evaluate(s, w, n_fluid, n_wall, nx, nxy, kernel, terms, prm, planes, pairs, dim)
    for k in range(s.x.shape[0]):
        a = s.index[k]
        if s.kind[k] == FLUID:  # the fluid sums exist for the fluid only
            shepard_out[a] = w.shepard[k]
            rho_cspm_out[a] = w.rho_cspm[k]
            own.div_r[a] = w.div_r[k]
            for j in range(dim * dim):
                cspm_inv_out[a, j] = w.cspm_inv[k, j]
        if not moments:
            own.rho[a] = s.rho[k]
            own.p[a] = s.p[k]
            own.free_surface[a] = s.free_surface[k]
            own.drho[a] = s.drho[k]
            own.de[a] = s.de[k]
            for d in range(dim):
                own.acc[a, d] = s.acc[k, d]
    return pairs
