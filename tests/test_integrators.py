"""Time integrators: order of accuracy on problems with known solutions, and the energy of a run.

Two levels:

* the update functions of :mod:`sphlab.integrators` (``drift_kick``, ``symplectic_corrector``),
  composed into one step per integrator as :func:`sphlab.schemes.wcsph.advance_fluid` composes them,
  drive a harmonic oscillator (x'' = -w^2 x), an exponentially relaxing density
  (rho' = -lam rho) and an energy with a closed form (e' = v . x, so e = e0 + (|x|^2 - |x0|^2)/2);
  the error against the exact solution at a fixed time must fall as dt^order;
* :meth:`sphlab.schemes.wcsph.WeaklyCompressible.advance` itself (the compiled time loop with the SPH
  rates) on a small free blob of water: the states at dt, dt/2, dt/4 converge at the same order,
  and the total energy (kinetic + internal + potential) is conserved to that order.

Both tables are keyed by the integrator names of :data:`sphlab.integrators.INTEGRATORS`; a new
integrator must be added to them (the first test says so), with its step and its order.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphlab.physics.models import (CSPM, ArtificialViscosity, DensityDiffusion, FluidModel, FreeSurface,
                                   LaminarViscosity, Smoothing, TaitEOS, TimeStepping, Walls)
from sphlab.schemes.wcsph import WeaklyCompressible
from sphlab.integrators import INTEGRATORS, drift_kick, symplectic_corrector
from sphlab.kernels import get_kernel
from sphlab.particles import FLUID, Particles
from sphlab.physics.eos import tait_b

# -- the update functions on problems with a closed-form solution ---------------------------------

W = 2.0  # rad/s, oscillator frequency
LAM = 1.5  # 1/s, density relaxation rate
T_END = 2.0  # s


def oscillator_rates(x, v, rho):
    """acc = -w^2 x, drho = -lam rho, de = v . x."""
    return -W * W * x, -LAM * rho, np.einsum("ij,ij->i", v, x)


def exact(x0, v0, rho0, e0, t):
    c, s = math.cos(W * t), math.sin(W * t)
    x = x0 * c + v0 / W * s
    v = -x0 * W * s + v0 * c
    rho = rho0 * math.exp(-LAM * t)
    e = e0 + 0.5 * (np.sum(x * x, axis=1) - np.sum(x0 * x0, axis=1))
    return x, v, rho, e


class State:
    def __init__(self, x, v, rho, e):
        self.x, self.v, self.rho, self.e = x.copy(), v.copy(), rho.copy(), e.copy()
        self.fluid = np.arange(len(x))  # the updates visit the particles listed here
        self.acc = None
        # the start of each step: drift_kick keeps it (no copy here, so a drift_kick that did not would fail)
        self.x0, self.v0, self.rho0, self.e0 = (np.zeros_like(a) for a in (x, v, rho, e))

    def rates(self):
        self.acc, self.drho, self.de = oscillator_rates(self.x, self.v, self.rho)

    def args(self):
        return (self.x, self.v, self.rho, self.e, self.x0, self.v0, self.rho0, self.e0,
                self.acc, self.drho, self.de, self.fluid, len(self.fluid))


def step_euler(s: State, dt: float) -> None:
    s.rates()
    drift_kick(*s.args(), dt, dt, False)


def step_symplectic_euler(s: State, dt: float) -> None:
    s.rates()
    drift_kick(*s.args(), dt, dt, True)


def step_symplectic(s: State, dt: float) -> None:
    s.rates()
    drift_kick(*s.args(), 0.5 * dt, 0.5 * dt, False)  # predictor to t + dt/2
    s.rates()  # rates at the half step
    symplectic_corrector(*s.args(), dt)


def step_predictor_corrector(s: State, dt: float) -> None:
    if s.acc is None:
        s.rates()  # the first step starts from the rates at the initial state
    drift_kick(*s.args(), 0.5 * dt, 0.5 * dt, False)  # predictor with the previous step's mid-step rates
    s.rates()  # rates at the half step, reused by the next predictor
    symplectic_corrector(*s.args(), dt)


# integrator name -> (one step composed from the update functions, its order of accuracy)
STEPS = {
    "euler": (step_euler, 1),
    "symplectic_euler": (step_symplectic_euler, 1),
    "symplectic": (step_symplectic, 2),
    "predictor_corrector": (step_predictor_corrector, 2),
}


def test_every_integrator_has_a_step_and_an_order():
    assert set(STEPS) == set(INTEGRATORS) == set(ADVANCE_ORDER), \
        "a new integrator needs its step in STEPS and its order in ADVANCE_ORDER"


def oscillator_errors(step, n_steps):
    rng = np.random.default_rng(11)
    x0 = rng.uniform(-1.0, 1.0, (4, 2))
    v0 = rng.uniform(-1.0, 1.0, (4, 2))
    rho0 = rng.uniform(900.0, 1100.0, 4)
    e0 = rng.uniform(0.0, 1.0, 4)
    s = State(x0, v0, rho0, e0)
    dt = T_END / n_steps
    for _ in range(n_steps):
        step(s, dt)
    xe, ve, rhoe, ee = exact(x0, v0, rho0, e0, T_END)
    return np.array([np.abs(s.x - xe).max(), np.abs(s.v - ve).max(), np.abs(s.rho / rhoe - 1.0).max(),
                     np.abs(s.e - ee).max()])


@pytest.mark.parametrize("name", list(STEPS))
def test_update_functions_reach_their_order_on_a_harmonic_oscillator(name):
    step, order = STEPS[name]
    ns = (200, 400, 800)
    errors = np.array([oscillator_errors(step, n) for n in ns])  # rows: dt; columns: x, v, rho, e
    # the error is C dt^p (1 + O(dt)); with w dt <= 0.02 the O(dt) term moves the slope between
    # two halvings by less than 0.05, so the observed order of every variable lies within 0.1 of p
    # (a first-order update in a second-order scheme, or a wrong sign, is off by 1 or more)
    observed = np.log2(errors[:-1] / errors[1:])
    assert np.all(np.abs(observed - order) < 0.1), (name, observed)
    # and the errors are those of a consistent scheme: C w dt^p with C of order one
    assert np.all(errors[-1] < 10.0 * (W * T_END / ns[-1]) ** order), (name, errors[-1])


# -- the compiled time loop on a free blob of water ----------------------------------------------

DX = 0.01
RHO0 = 1000.0
C0 = 20.0
G = 9.81
ADVANCE_ORDER = {"euler": 1, "symplectic_euler": 1, "symplectic": 2, "predictor_corrector": 2}


def blob_model(integrator: str) -> FluidModel:
    """Inviscid (mu = 0: the Morris term is not in the energy equation), artificial viscosity on
    (its dissipation goes into the internal energy), gravity on, no density diffusion, no walls."""
    kernel = get_kernel("cubic_spline")
    h = 1.2 * DX
    return FluidModel(
        smoothing=Smoothing(h, kernel.radius(h)), eos=TaitEOS(RHO0, tait_b(RHO0, C0, 7.0), 7.0, C0),
        gravity=(0.0, -G), artificial_viscosity=ArtificialViscosity(0.1, 0.0), laminar_viscosity=LaminarViscosity(0.0),
        density_diffusion=DensityDiffusion("none", 0.0), cspm=CSPM(), free_surface=FreeSurface(),
        walls=Walls("adami", 1.0, DX, 1.0), time_stepping=TimeStepping(integrator, 0.25))


def blob() -> Particles:
    """12 x 12 particles of water with a smooth shearing and compressing velocity field (1 m/s)."""
    i, j = np.meshgrid(np.arange(12), np.arange(12))
    x = np.column_stack([(i.ravel() + 0.5) * DX, (j.ravel() + 0.5) * DX])
    size = 12 * DX
    v = np.column_stack([np.sin(2 * np.pi * x[:, 1] / size), 0.5 * np.sin(2 * np.pi * x[:, 0] / size)])
    rng = np.random.default_rng(5)
    rho = RHO0 * (1.0 + rng.uniform(-2e-3, 2e-3, len(x)))  # pressure waves from the start
    return Particles.create(x, FLUID, v=v, rho=rho, m=rho * DX * DX, T=20.0)


def run_blob(integrator: str, dt: float, t_end: float) -> Particles:
    particles = blob()
    scheme = WeaklyCompressible(kernel=get_kernel("cubic_spline"), model=blob_model(integrator),
                                domain=(np.array([-0.1, -0.1]), np.array([0.22, 0.22])))
    scheme.prepare(particles)
    scheme.set_dt(dt)
    steps, t = scheme.advance(particles, 0.0, t_end, 10**6)
    assert t == pytest.approx(t_end, abs=1e-12) and steps == round(t_end / dt)
    return particles


def total_energy(p: Particles) -> float:
    """sum m (e + |v|^2 / 2 + g y): kinetic + internal + potential."""
    return float(np.sum(p.m * (p.e + 0.5 * np.sum(p.v * p.v, axis=1) + G * p.x[:, 1])))


@pytest.mark.parametrize("name", list(ADVANCE_ORDER))
def test_advance_converges_at_its_order_and_conserves_total_energy(name):
    order = ADVANCE_ORDER[name]
    t_end = 0.01  # s: 0.5 sound crossings of the blob; 1 m/s moves a particle by dx
    # the acoustic CFL limit is 0.25 h / c0 = 1.5e-4 s; from 2e-5 s down the first-order schemes
    # are in their asymptotic range (at 1e-4 s their error still has a visible dt^2 part)
    dts = (2e-5, 1e-5, 5e-6, 2.5e-6)
    runs = [run_blob(name, dt, t_end) for dt in dts]
    # self-convergence: |u(dt) - u(dt/2)| = C dt^p (1 + O(dt)), so successive differences fall
    # by 2^p; the O(dt) part moves the first slope by up to 0.2 and the second by up to 0.1 (a
    # first-order update inside the second-order scheme gives 1, not 2)
    for field in ("x", "v", "rho"):
        diffs = np.array([np.abs(getattr(a, field) - getattr(b, field)).max() for a, b in zip(runs[:-1], runs[1:])])
        observed = np.log2(diffs[:-1] / diffs[1:])
        assert abs(observed[0] - order) < 0.2 and abs(observed[1] - order) < 0.1, (name, field, observed)
    # total energy (kinetic + internal + potential): the rates conserve it exactly (test_fluid),
    # so its change over the run is the integrator's truncation error; it must fall at least as
    # dt^p (the symmetric scheme does better, about dt^4, until round-off at ~1e-10 of the
    # kinetic energy; so only the first three step sizes are compared)
    start = blob()
    e0 = total_energy(start)
    kinetic0 = float(np.sum(0.5 * start.m * np.sum(start.v ** 2, axis=1)))
    drift = np.array([abs(total_energy(p) - e0) for p in runs]) / kinetic0
    # a first-order step changes the energy by ~dt^2 |a|^2 / 2 per unit mass; the pressure waves
    # of the 0.2 % density noise give |a| ~ c0^2 2e-3 / dx = 80 m/s^2, so over t_end the change is
    # ~t_end dt |a|^2 = 1.3e-3 J/kg against 0.16 J/kg of kinetic energy: below 1e-2 of it
    assert drift[0] < 1e-2, (name, drift)
    energy_order = np.log2(drift[:2] / drift[1:3])
    assert np.all(energy_order > order - 0.2), (name, drift, energy_order)
