"""Time integration of the fluid: explicit (forward) Euler, symplectic Euler and the symplectic
position-Verlet scheme, and the CFL time step.

The rate evaluation lives in :mod:`sphlab.schemes.fluid`; :func:`sphlab.schemes.fluid.advance_fluid` composes one
step from the updates below:

* ``"euler"`` (the paper's): x += dt v^n, v += dt a^n, rho += dt drho^n;
* ``"symplectic_euler"``: v += dt a^n, then x += dt v^(n+1) (semi-implicit, kick then drift);
* ``"symplectic"``: predictor to t + dt/2, rates there, then the corrector (Monaghan 2005;
  DualSPHysics), second order, two rate evaluations per step;
* ``"predictor_corrector"``: the same predictor and corrector, but the predictor uses the rates
  of the previous step's (mid-step) evaluation instead of new ones, as the predict-evaluate-correct
  integrator of PySPH does (Ramachandran et al. 2021): second order, one rate evaluation per step.
  Its first step starts from an evaluation at the initial state.

The updates loop over the fluid particles listed in ``fluid`` (the first ``n_fluid`` entries).
"""

from __future__ import annotations

import numpy as np

from ._jit import jit, prange
from .particles import FLUID

INTEGRATORS = {"euler": 0, "symplectic_euler": 1, "symplectic": 2, "predictor_corrector": 3}
EVALUATIONS_PER_STEP = {"euler": 1, "symplectic_euler": 1, "symplectic": 2, "predictor_corrector": 1}


@jit()
def stable_step(v, acc, kind, prm, mu):
    """CFL time step: min of the acoustic limit cfl h / (c0 + max|v|), the force limit
    0.25 sqrt(h / max|a|) and the viscous limit 0.125 h^2 rho0 / mu (Monaghan 1992; Morris 1997).
    (max|v| as the square root of the largest |v|^2: the same number, one square root.)"""
    v2max = 0.0
    a2max = 0.0
    for a in range(v.shape[0]):
        if kind[a] == FLUID:
            v2max = max(v2max, v[a, 0] ** 2 + v[a, 1] ** 2)
            a2max = max(a2max, acc[a, 0] ** 2 + acc[a, 1] ** 2)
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
def drift_kick(x, v, rho, e, x_start, v_start, rho_start, e_start, acc, drho, de, fluid, n_fluid, dt_x, dt_v, use_new_v):
    """Keep the state at the start of the step (x_start = x, v_start = v, rho_start = rho,
    e_start = e), then x = x_start + dt_x v (v new if use_new_v else v_start), v = v_start + dt_v a,
    rho = rho_start + dt_v drho: the paper's explicit Euler (section 3.4) with use_new_v False,
    symplectic Euler (kick then drift; Leimkuhler & Reich 2004) with use_new_v True, and the
    predictor of Monaghan (2005). (Keeping the start here spares a pass over the particles.)"""
    for i in prange(n_fluid):
        a = np.uint64(fluid[i])  # never negative: the loads need no wraparound
        x0 = x[a, 0]
        x1 = x[a, 1]
        v0 = v[a, 0]
        v1 = v[a, 1]
        x_start[a, 0] = x0
        x_start[a, 1] = x1
        v_start[a, 0] = v0
        v_start[a, 1] = v1
        rho_start[a] = rho[a]
        e_start[a] = e[a]
        v[a, 0] = v0 + dt_v * acc[a, 0]
        v[a, 1] = v1 + dt_v * acc[a, 1]
        if use_new_v:
            x[a, 0] = x0 + dt_x * v[a, 0]
            x[a, 1] = x1 + dt_x * v[a, 1]
        else:
            x[a, 0] = x0 + dt_x * v0
            x[a, 1] = x1 + dt_x * v1
        rho[a] = rho_start[a] + dt_v * drho[a]
        e[a] = e_start[a] + dt_v * de[a]


@jit(parallel=True)
def symplectic_corrector(x, v, rho, e, x_start, v_start, rho_start, e_start, acc, drho, de, fluid, n_fluid, dt):
    """Corrector of the symplectic position-Verlet scheme (Monaghan 2005; DualSPHysics):
    v = v_start + dt a, x = x_start + dt (v_start + v)/2, rho = rho_start (2 - eps)/(2 + eps), eps = -drho/rho dt."""
    for i in prange(n_fluid):
        a = np.uint64(fluid[i])  # never negative: the loads need no wraparound
        v[a, 0] = v_start[a, 0] + dt * acc[a, 0]
        v[a, 1] = v_start[a, 1] + dt * acc[a, 1]
        x[a, 0] = x_start[a, 0] + 0.5 * dt * (v_start[a, 0] + v[a, 0])
        x[a, 1] = x_start[a, 1] + 0.5 * dt * (v_start[a, 1] + v[a, 1])
        eps = -drho[a] / rho[a] * dt
        rho[a] = rho_start[a] * (2.0 - eps) / (2.0 + eps)
        e[a] = e_start[a] + dt * de[a]
