"""Time integration of the fluid: explicit (forward) Euler, symplectic Euler and the symplectic
position-Verlet scheme, and the CFL time step.

The rate evaluation lives in :mod:`sphlab.schemes.wcsph`; its stepping loop
(:func:`sphlab.schemes.wcsph.stepper.advance_fluid`) calls the step of the integrator by name:

* ``"euler"`` (the paper's): x += dt v^n, v += dt a^n, rho += dt drho^n;
* ``"symplectic_euler"``: v += dt a^n, then x += dt v^(n+1) (semi-implicit, kick then drift);
* ``"symplectic"``: predictor to t + dt/2, rates there, then the corrector (Monaghan 2005;
  DualSPHysics), second order, two rate evaluations per step;
* ``"predictor_corrector"``: the same predictor and corrector, but the predictor uses the rates
  of the previous step's (mid-step) evaluation instead of new ones, as the predict-evaluate-correct
  integrator of PySPH does (Ramachandran et al. 2021): second order, one rate evaluation per step.
  Its first step starts from an evaluation at the initial state.

The updates loop over the fluid particles listed in ``fluid`` (the first ``n_fluid`` entries),
in ``dim`` dimensions (a compile-time constant). The steps take the scheme's state ``s`` (a
:class:`~sphlab.schemes.wcsph.state.SortedState`); the parallel updates take its arrays, bound
before their parallel loop (an array read from a tuple inside ``prange`` can be written to a
copy and lost).
"""

from __future__ import annotations

import numpy as np

from ._jit import jit, prange
from .particles import FLUID
from .vectors import add, dot, load, scale, store

EULER, SYMPLECTIC_EULER, SYMPLECTIC, PREDICTOR_CORRECTOR = 0, 1, 2, 3
INTEGRATORS = {"euler": EULER, "symplectic_euler": SYMPLECTIC_EULER, "symplectic": SYMPLECTIC,
               "predictor_corrector": PREDICTOR_CORRECTOR}
EVALUATIONS_PER_STEP = {"euler": 1, "symplectic_euler": 1, "symplectic": 2, "predictor_corrector": 1}


@jit()
def stable_step(v, acc, kind, prm, mu, dim=2):
    """CFL time step: min of the acoustic limit cfl h / (c0 + max|v|), the force limit
    0.25 sqrt(h / max|a|) and the viscous limit 0.125 h^2 rho0 / mu (Monaghan 1992; Morris 1997).
    (max|v| as the square root of the largest |v|^2: the same number, one square root.)"""
    v2max = 0.0
    a2max = 0.0
    for a in range(v.shape[0]):
        if kind[a] == FLUID:
            v_a = load(v, a, dim)
            acc_a = load(acc, a, dim)
            v2max = max(v2max, dot(v_a, v_a))
            a2max = max(a2max, dot(acc_a, acc_a))
    vmax = np.sqrt(v2max)
    amax = np.sqrt(a2max)
    h = prm.h
    dt = prm.cfl * h / (prm.c0 + vmax)
    if amax > 0.0:
        dt = min(dt, 0.25 * np.sqrt(h / amax))
    if mu > 0.0:
        dt = min(dt, 0.125 * h * h * prm.rho0 / mu)
    return dt


@jit(parallel=True)
def drift_kick(x, v, rho, e, x_start, v_start, rho_start, e_start, acc, drho, de, fluid, n_fluid, dt_x, dt_v, use_new_v,
               dim=2):
    """Keep the state at the start of the step (x_start = x, v_start = v, rho_start = rho,
    e_start = e), then x = x_start + dt_x v (v new if use_new_v else v_start), v = v_start + dt_v a,
    rho = rho_start + dt_v drho: the paper's explicit Euler (section 3.4) with use_new_v False,
    symplectic Euler (kick then drift; Leimkuhler & Reich 2004) with use_new_v True, and the
    predictor of Monaghan (2005). (Keeping the start here spares a pass over the particles.)"""
    for i in prange(n_fluid):
        a = np.uint64(fluid[i])  # never negative: the loads need no wraparound
        x_a = load(x, a, dim)
        v_a = load(v, a, dim)
        store(x_start, a, x_a)
        store(v_start, a, v_a)
        rho_start[a] = rho[a]
        e_start[a] = e[a]
        v_new = add(v_a, scale(dt_v, load(acc, a, dim)))
        store(v, a, v_new)
        v_drift = v_new if use_new_v else v_a  # (stored after the choice: see sphlab.schemes.wcsph.sort.gather_state)
        store(x, a, add(x_a, scale(dt_x, v_drift)))
        rho[a] = rho_start[a] + dt_v * drho[a]
        e[a] = e_start[a] + dt_v * de[a]


@jit(parallel=True)
def symplectic_corrector(x, v, rho, e, x_start, v_start, rho_start, e_start, acc, drho, de, fluid, n_fluid, dt, dim=2):
    """Corrector of the symplectic position-Verlet scheme (Monaghan 2005; DualSPHysics):
    v = v_start + dt a, x = x_start + dt (v_start + v)/2, rho = rho_start (2 - eps)/(2 + eps), eps = -drho/rho dt."""
    for i in prange(n_fluid):
        a = np.uint64(fluid[i])  # never negative: the loads need no wraparound
        v_start_a = load(v_start, a, dim)
        v_new = add(v_start_a, scale(dt, load(acc, a, dim)))
        store(v, a, v_new)
        store(x, a, add(load(x_start, a, dim), scale(0.5 * dt, add(v_start_a, v_new))))
        eps = -drho[a] / rho[a] * dt
        rho[a] = rho_start[a] * (2.0 - eps) / (2.0 + eps)
        e[a] = e_start[a] + dt * de[a]


# -- the step of each integrator, as the stepping loop calls it ---------------------------------


@jit()
def forward_euler_step(s, fluid, n_fluid, dt, dim):
    """``"euler"``, the paper's (section 3.4): x += dt v^n, v += dt a^n, rho += dt drho^n, with
    the rates of the state at the start of the step."""
    drift_kick(s.x, s.v, s.rho, s.e, s.x_start, s.v_start, s.rho_start, s.e_start, s.acc, s.drho, s.de, fluid,
               n_fluid, dt, dt, False, dim)


@jit()
def symplectic_euler_step(s, fluid, n_fluid, dt, dim):
    """``"symplectic_euler"``: v += dt a^n, then x += dt v^(n+1) (Leimkuhler & Reich 2004)."""
    drift_kick(s.x, s.v, s.rho, s.e, s.x_start, s.v_start, s.rho_start, s.e_start, s.acc, s.drho, s.de, fluid,
               n_fluid, dt, dt, True, dim)


@jit()
def midpoint_predictor(s, fluid, n_fluid, dt, dim):
    """The first half of ``"symplectic"`` and ``"predictor_corrector"`` (Monaghan 2005): the
    state at t + dt/2 from the latest rates (the step's own, or with the predictor-corrector
    those of the previous step's mid-step evaluation)."""
    drift_kick(s.x, s.v, s.rho, s.e, s.x_start, s.v_start, s.rho_start, s.e_start, s.acc, s.drho, s.de, fluid,
               n_fluid, 0.5 * dt, 0.5 * dt, False, dim)


@jit()
def midpoint_corrector(s, fluid, n_fluid, dt, dim):
    """The second half: the whole step from the start of the step with the rates evaluated at
    t + dt/2 (:func:`symplectic_corrector`)."""
    symplectic_corrector(s.x, s.v, s.rho, s.e, s.x_start, s.v_start, s.rho_start, s.e_start, s.acc, s.drho, s.de,
                         fluid, n_fluid, dt, dim)
