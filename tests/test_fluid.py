"""Tests of the weakly compressible scheme (sphlab.schemes.wcsph) and of its pair functions (sphlab.physics).

Each tolerance is stated and justified next to its assertion. The rates are computed by
WeaklyCompressible.evaluate (the sort by cell with the equation of state, the wall and fluid sums,
the rates pass); the identities are checked for all five kernels, the CSPM and time
loop tests use the default cubic spline, to keep the compile time (paid once per source tree,
then cached) within a minute.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import sphlab
from sphlab.boundaries import reflect_off_planes
from sphlab.schemes.wcsph import FluidParams, WeaklyCompressible
from sphlab.integrators import INTEGRATORS, stable_step
from sphlab.kernels import KERNELS, get_kernel
from sphlab.neighbours import neighbour_lists
from sphlab.particles import FLUID, VIRTUAL, Particles
from sphlab.physics.continuity import continuity_ab, density_diffusion_ab
from sphlab.physics.correction import cspm_gradient, invert_2x2, shepard_density
from sphlab.physics.energy import energy_rate_ab
from sphlab.physics.eos import tait_b, tait_c0, tait_density, tait_pressure
from sphlab.physics.models import (CSPM, ArtificialViscosity, DensityDiffusion, FluidModel, FreeSurface,
                                   LaminarViscosity, Smoothing, TaitEOS, TimeStepping, Walls)
from sphlab.physics.momentum import pressure_ab
from sphlab.physics.viscosity import monaghan_pi_ab, morris_viscosity_ab

DX = 0.01
RHO0 = 1000.0
GAMMA = 7.0
C0 = 20.0
KERNEL_NAMES = list(KERNELS)
CUBIC = "cubic_spline"

def make_model(kernel_name: str = CUBIC, **groups) -> FluidModel:
    """The models for spacing DX with h = 2.4 DX / support (21 neighbours, as the cases use):
    artificial and laminar viscosity on, no gravity, no density diffusion, no CSPM; ``groups``
    replace whole groups (e.g. ``gravity=(0.0, -9.81)``)."""
    kernel = get_kernel(kernel_name)
    h = 2.4 * DX / kernel.support
    model = FluidModel(
        smoothing=Smoothing(h, kernel.radius(h)), eos=TaitEOS(RHO0, tait_b(RHO0, C0, GAMMA), GAMMA, C0),
        gravity=(0.0, 0.0), artificial_viscosity=ArtificialViscosity(0.1, 0.2),
        laminar_viscosity=LaminarViscosity(1.0e-3), density_diffusion=DensityDiffusion("none", 0.1),
        cspm=CSPM(False, False, 0.95), free_surface=FreeSurface(False, 1.5), walls=Walls("adami", 1.0, DX, 1.0),
        time_stepping=TimeStepping("symplectic", 0.25))
    return model._replace(**groups)


def diffusion(form: str) -> DensityDiffusion:
    return DensityDiffusion(form, 0.1)


def lattice(nx: int, ny: int, origin=(0.0, 0.0), jitter: float = 0.0, seed: int = 0) -> np.ndarray:
    """Square lattice of spacing DX, cell-centred from ``origin``, perturbed by up to ``jitter`` DX."""
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    x = np.column_stack([origin[0] + (i.ravel() + 0.5) * DX, origin[1] + (j.ravel() + 0.5) * DX])
    if jitter:
        x += np.random.default_rng(seed).uniform(-jitter, jitter, x.shape) * DX
    return np.ascontiguousarray(x)


def random_cloud(seed: int = 1):
    """289 fluid particles: perturbed lattice, random velocities, densities within +-1 %, masses +-20 %."""
    rng = np.random.default_rng(seed)
    x = lattice(17, 17, jitter=0.25, seed=seed)
    n = len(x)
    v = rng.normal(0.0, 0.5, (n, 2))
    rho = RHO0 * (1.0 + rng.uniform(-0.01, 0.01, n))
    m = RHO0 * DX * DX * rng.uniform(0.8, 1.2, n)
    return x, v, rho, m


def rate_evaluation(kernel_name, prm, x, v, rho, m, kind=None, search="grid"):
    """One rate evaluation (WeaklyCompressible.evaluate) at the given state. Returns (drho, acc,
    de, particles after it, the evaluation's arrays by name)."""
    n = len(x)
    kind = np.zeros(n, dtype=np.int8) if kind is None else kind
    particles = Particles.create(x, kind, v=v, rho=rho, m=m)
    margin = 2.0 * prm.smoothing.support_radius
    scheme = WeaklyCompressible(kernel=get_kernel(kernel_name), model=prm, search=search,
                                domain=(x.min(axis=0) - margin, x.max(axis=0) + margin))
    scheme.prepare(particles)
    out = scheme.evaluate(particles)
    return out["drho"], out["acc"], out["de"], particles, out


def pairs_within_support(x, radius):
    """All ordered neighbour pairs (a, b), a != b, |x_a - x_b| <= radius."""
    start, index = neighbour_lists(x, radius, "direct")
    a = np.repeat(np.arange(len(x)), np.diff(start))
    return a, index


def vectorised(f):
    """A compiled scalar kernel function applied elementwise."""
    return np.vectorize(f, otypes=[np.float64])


# ---------------------------------------------------------------------------------------------
# 1. Linear momentum: pair forces are antisymmetric
# ---------------------------------------------------------------------------------------------


def relative_energy_rate(m, v, acc, de):
    """|sum_a m_a (de_a + v_a . a_a)| / sum_a (|m_a de_a| + |m_a v_a . a_a|): the total energy's
    rate relative to its terms (which must not all vanish)."""
    kinetic = m * np.einsum("ij,ij->i", v, acc)
    internal = m * de
    scale = np.abs(kinetic).sum() + np.abs(internal).sum()
    assert scale > 0.0
    return abs(kinetic.sum() + internal.sum()) / scale


def relative_momentum_residual(m, acc):
    """|sum_a m_a a_a| / sum_a |m_a a_a| (largest component)."""
    f = m[:, None] * acc
    return np.abs(f.sum(axis=0)).max() / np.abs(f).sum()


# Each pair force is computed twice (in a's gather sum and in b's) by the same formula with the
# operands in the other order, so the two copies cancel to a few ulps of the pair force; the
# ~6000 pair residuals, summed with random signs, leave ~1e-15 of sum_a |m_a a_a| (observed
# ~1e-17). A non-antisymmetric term (a one-sided density, c_a instead of the pair mean, a
# missing half of the viscous pair) leaves a residual of order the density spread, 1e-2: 1e-12
# separates the two by ten decades.
MOMENTUM_RTOL = 1e-12


@pytest.mark.parametrize("kernel_name", KERNEL_NAMES)
@pytest.mark.parametrize("form", ["none", "molteni_colagrossi", "fourtakas"])
def test_momentum_conserved(kernel_name, form):
    x, v, rho, m = random_cloud()
    prm = make_model(kernel_name, density_diffusion=diffusion(form))
    _, acc, _, particles, _ = rate_evaluation(kernel_name, prm, x, v, rho, m)
    assert np.all(np.isfinite(acc))
    # the rates are of this state: p from the Tait equation (1e-12: the gamma = 7 power by
    # multiplications and the general power differ by a few ulps of (rho/rho0)^7 ~ 1e-16 B)
    np.testing.assert_allclose(particles.p, tait_pressure.py_func(rho, RHO0, prm.eos.b, GAMMA), rtol=1e-12, atol=1e-9)
    # the forces must be far from zero, or the ratio below would test nothing
    assert np.abs(m[:, None] * acc).sum() > 1e3 * RHO0 * DX * DX
    assert relative_momentum_residual(m, acc) < MOMENTUM_RTOL


def random_cloud_3d(seed: int = 6):
    """343 fluid particles in 3D: a perturbed cubic lattice of spacing DX, random velocities,
    densities within +-1 %, masses +-20 %."""
    rng = np.random.default_rng(seed)
    i, j, k = np.meshgrid(np.arange(7), np.arange(7), np.arange(7), indexing="ij")
    x = (np.column_stack([i.ravel(), j.ravel(), k.ravel()]) + 0.5) * DX
    x += rng.uniform(-0.25, 0.25, x.shape) * DX
    n = len(x)
    v = rng.normal(0.0, 0.5, (n, 3))
    rho = RHO0 * (1.0 + rng.uniform(-0.01, 0.01, n))
    m = RHO0 * DX ** 3 * rng.uniform(0.8, 1.2, n)
    return np.ascontiguousarray(x), v, rho, m


def test_momentum_and_energy_identities_in_3d():
    """The identities of the two tests above with vectors of three components: the pair forces
    are antisymmetric (momentum to round-off, laminar viscosity and density diffusion on), and
    without laminar viscosity the kinetic and internal energy rates cancel."""
    x, v, rho, m = random_cloud_3d()
    gravity = (0.0, 0.0, 0.0)
    prm = make_model(CUBIC, density_diffusion=diffusion("fourtakas"), gravity=gravity,
                     laminar_viscosity=LaminarViscosity(1.0))
    _, acc, _, _, _ = rate_evaluation(CUBIC, prm, x, v, rho, m)
    assert acc.shape == (len(x), 3)
    assert np.abs(m[:, None] * acc).sum() > 1e3 * RHO0 * DX ** 3
    assert relative_momentum_residual(m, acc) < MOMENTUM_RTOL
    inviscid = make_model(CUBIC, density_diffusion=diffusion("fourtakas"), gravity=gravity,
                          laminar_viscosity=LaminarViscosity(0.0))
    _, acc, de, _, _ = rate_evaluation(CUBIC, inviscid, x, v, rho, m)
    assert relative_energy_rate(m, v, acc, de) < 1e-12


def test_momentum_direct_search_and_cspm_gradient():
    """The direct (all-pairs) search gives the same conserving rates; the CSPM pressure gradient
    is not antisymmetric, and the same measure sees it."""
    x, v, rho, m = random_cloud(seed=2)
    prm = make_model(CUBIC, density_diffusion=diffusion("fourtakas"))
    _, acc_grid, _, _, _ = rate_evaluation(CUBIC, prm, x, v, rho, m)
    _, acc, _, _, _ = rate_evaluation(CUBIC, prm, x, v, rho, m, search="direct")
    assert relative_momentum_residual(m, acc) < MOMENTUM_RTOL
    # the same sums in another neighbour order: round-off of the pair sum, 1e-12 of its terms
    scale = np.abs(m[:, None] * acc).sum() / len(x)
    np.testing.assert_allclose(m[:, None] * acc, m[:, None] * acc_grid, rtol=0, atol=1e-12 * scale)
    cspm = prm._replace(cspm=CSPM(gradient=True, threshold=2.0))
    _, acc_cspm, _, _, _ = rate_evaluation(CUBIC, cspm, x, v, rho, m)
    # CSPM trades conservation for consistency: its residual is of order one, not round-off
    assert relative_momentum_residual(m, acc_cspm) > 1e-6


def random_pairs(count: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        h = 1.3 * DX
        r_ab = rng.uniform(-2.0 * h, 2.0 * h, 2)
        v_ab = rng.normal(0.0, 1.0, 2)
        rho_a, rho_b = RHO0 * (1.0 + rng.uniform(-0.02, 0.02, 2))
        p_a, p_b = rng.uniform(-500.0, 3000.0, 2)
        m_a, m_b = RHO0 * DX * DX * rng.uniform(0.5, 1.5, 2)
        dwdr = get_kernel(CUBIC).dwdr(float(np.hypot(*r_ab)), h)
        gw_ab = dwdr / max(float(np.hypot(*r_ab)), 1e-12 * h) * r_ab  # grad_a W_ab; grad_b W_ba = -gw_ab
        yield h, r_ab, v_ab, rho_a, rho_b, p_a, p_b, m_a, m_b, gw_ab


def test_pair_functions_are_antisymmetric():
    """F_ab = -F_ba for the pair functions called with a and b swapped (r_ba = -r_ab, v_ba = -v_ab,
    grad W_ba = -grad W_ab)."""
    model = make_model(CUBIC)
    for h, r_ab, v_ab, rho_a, rho_b, p_a, p_b, m_a, m_b, gw_ab in random_pairs(200):
        r2 = float(r_ab @ r_ab)
        rho_mean = 0.5 * (rho_a + rho_b)
        inv_eta = 1.0 / (r2 + 0.01 * h * h)
        pi_ab = monaghan_pi_ab(float(v_ab @ r_ab), inv_eta, h, C0, rho_mean, model.artificial_viscosity.alpha, model.artificial_viscosity.beta)
        # Pi depends on the pair only through v_ab . r_ab, r^2 and the pair means, all symmetric
        # in a and b, so Pi_ba = Pi_ab and one value serves both particles. Eq. (8) by hand:
        # Pi = (-alpha c mu + beta mu^2) / rho_mean, mu = h v.r / (r^2 + 0.01 h^2) when v.r < 0
        # (a few operations in another order: 1e-14)
        vr = float(v_ab @ r_ab)
        mu_ab = h * vr / (r2 + 0.01 * h * h)
        by_hand = (-model.artificial_viscosity.alpha * C0 * mu_ab + model.artificial_viscosity.beta * mu_ab**2) / rho_mean if vr < 0 else 0.0
        assert pi_ab == pytest.approx(by_hand, rel=1e-14, abs=0.0)
        pi_ba = pi_ab
        # Pi_ab >= 0 (dissipative) when approaching, zero when receding
        assert pi_ab >= 0.0 and (pi_ab == 0.0) == (v_ab @ r_ab >= 0.0)
        # force on a from b: m_a dv_a = -m_a s_ab grad W_ab; on b from a: -m_b s_ba grad W_ba.
        # The two products round differently: 4 ulps (1e-15) of the force is their bound.
        pr_a, pr_b = p_a / rho_a**2, p_b / rho_b**2
        f_ab = -m_a * pressure_ab(m_b, pr_a, pr_b, pi_ab) * gw_ab
        f_ba = -m_b * pressure_ab(m_a, pr_b, pr_a, pi_ba) * (-gw_ab)
        np.testing.assert_allclose(f_ab, -f_ba, rtol=1e-15, atol=1e-15 * np.abs(f_ab).max())
        # laminar viscosity (Morris): m_a k_ab v_ab + m_b k_ba v_ba = 0, and k_ab <= 0 (it damps v_ab)
        r_dot_gw = float(r_ab @ gw_ab)  # (-r_ab) . (-gw_ab) is the same number
        k_ab = morris_viscosity_ab(m_b, model.laminar_viscosity.mu, model.laminar_viscosity.mu, rho_a, rho_b, r_dot_gw, inv_eta)
        k_ba = morris_viscosity_ab(m_a, model.laminar_viscosity.mu, model.laminar_viscosity.mu, rho_b, rho_a, r_dot_gw, inv_eta)
        assert k_ab <= 0.0
        np.testing.assert_allclose(m_a * k_ab * v_ab, -(m_b * k_ba * -v_ab), rtol=1e-15, atol=0.0)
        # density diffusion: V_a D_ab + V_b D_ba = 0 (volume-weighted antisymmetry), for both forms
        for hydro in (0.0, RHO0 * (-9.81 * r_ab[1]) / C0**2):
            d_ab = density_diffusion_ab(rho_a, rho_b, m_b / rho_b, r_dot_gw, inv_eta, hydro, model.density_diffusion.delta, h, C0)
            d_ba = density_diffusion_ab(rho_b, rho_a, m_a / rho_a, r_dot_gw, inv_eta, -hydro, model.density_diffusion.delta, h, C0)
            assert abs(m_a / rho_a * d_ab + m_b / rho_b * d_ba) <= 1e-14 * abs(m_a / rho_a * d_ab) + 1e-300
        # continuity and energy: v_ba . grad W_ba = v_ab . grad W_ab (negation is exact), so each particle
        # gets the same pair term, with the other's mass: m_a e_ab = m_b e_ba (eq. 5 splits the
        # pair work evenly, which makes the total energy exact; see the energy test below)
        v_dot_gw = float(v_ab @ gw_ab)
        assert continuity_ab(m_b, v_dot_gw) / m_b == pytest.approx(v_dot_gw, rel=1e-15)  # m x / m: 1 ulp
        e_ab = energy_rate_ab(m_b, pr_a, pr_b, pi_ab, v_dot_gw)
        e_ba = energy_rate_ab(m_a, pr_b, pr_a, pi_ba, v_dot_gw)
        assert m_a * e_ab == pytest.approx(m_b * e_ba, rel=1e-15, abs=1e-300)


# ---------------------------------------------------------------------------------------------
# Energy: the exchange between kinetic and internal energy is exact (Monaghan 1992)
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kernel_name", KERNEL_NAMES)
def test_total_energy_rate_vanishes_without_laminar_viscosity(kernel_name):
    """d/dt [sum_a m_a (e_a + v_a^2 / 2)] = sum_a m_a (de_a + v_a . a_a) = 0 for eqs. (4), (5) and (8)
    without gravity: symmetrising sum_ab m_a m_b S_ab v_a . grad W_ab gives 1/2 sum_ab m_a m_b S_ab
    v_ab . grad W_ab, the total of m_a de_a. (The Morris term is not in eq. (5), so mu = 0.)"""
    x, v, rho, m = random_cloud(seed=4)
    prm = make_model(kernel_name, laminar_viscosity=LaminarViscosity(0.0))
    _, acc, de, _, _ = rate_evaluation(kernel_name, prm, x, v, rho, m)
    # Same round-off argument as for momentum (pairs summed twice in another order): 1e-12.
    assert relative_energy_rate(m, v, acc, de) < 1e-12


# ---------------------------------------------------------------------------------------------
# 2. Mass
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kernel_name", KERNEL_NAMES)
@pytest.mark.parametrize("form", ["molteni_colagrossi", "fourtakas"])
def test_density_diffusion_conserves_volume_weighted_density(kernel_name, form):
    """sum_a V_a D_a = 0: the delta-SPH summand times V_a V_b is antisymmetric in a and b, for the
    hydrostatic correction too (g . r_ab changes sign). At rest the continuity term and the
    viscous terms vanish exactly, so drho is the diffusion alone. (The continuity term itself has
    no such identity: sum_a m_b v_ab . grad W_ab over pairs is sum (m_a + m_b) v_ab . grad W_ab,
    which is not zero, so it is not tested.)"""
    x, _, rho, m = random_cloud(seed=5)
    prm = make_model(kernel_name, density_diffusion=diffusion(form), gravity=(0.0, -9.81))
    drho, _, _, _, _ = rate_evaluation(kernel_name, prm, x, np.zeros_like(x), rho, m)
    weighted = m / rho * drho
    assert np.abs(weighted).sum() > 0.0
    # Pairs counted twice with another operand order, as for momentum: 1e-12.
    assert abs(weighted.sum()) < 1e-12 * np.abs(weighted).sum()


def small_tank():
    """An 8 x 8 block of water over three layers of dummy wall particles (Adami), under gravity."""
    fluid = lattice(8, 8)
    wall = lattice(14, 3, origin=(-3 * DX, -3 * DX))
    particles = Particles.create(fluid, FLUID, rho=RHO0, m=RHO0 * DX * DX, T=20.0).concat(
        Particles.create(wall, VIRTUAL, rho=RHO0, m=RHO0 * DX * DX, T=20.0))
    rng = np.random.default_rng(6)
    fl = particles.kind == FLUID
    particles.m[fl] *= rng.uniform(0.9, 1.1, fl.sum())  # unequal masses: nothing may average them
    particles.v[fl] = rng.normal(0.0, 0.05, (fl.sum(), 2))
    return particles


@pytest.mark.parametrize("integrator", list(INTEGRATORS))
def test_advance_never_changes_masses(integrator):
    particles = small_tank()
    prm = make_model(CUBIC, gravity=(0.0, -9.81), density_diffusion=diffusion("fourtakas"), cspm=CSPM(True, True),
                     free_surface=FreeSurface(True), time_stepping=TimeStepping(integrator, 0.25))
    scheme = WeaklyCompressible(kernel=get_kernel(CUBIC), model=prm,
                                domain=(np.array([-0.1, -0.1]), np.array([0.2, 0.2])))
    scheme.prepare(particles)
    scheme.set_dt(None)
    m_before = particles.m.copy()
    total_before = math.fsum(particles.m)
    sum_before = particles.m.sum()
    x_before = particles.x.copy()
    rho_before = particles.rho.copy()
    kind_before = particles.kind.copy()
    steps, t = scheme.advance(particles, 0.0, 1.0, 25)
    assert steps == 25 and t > 0.0
    fl = kind_before == FLUID
    # the run did something: the fluid moved and its density changed
    assert np.abs(particles.x[fl] - x_before[fl]).max() > 0.0
    assert np.abs(particles.rho[fl] - rho_before[fl]).max() > 0.0
    # masses are never written: bit for bit the same, and so are their sums
    assert particles.m.tobytes() == m_before.tobytes()
    assert particles.m.sum() == sum_before and math.fsum(particles.m) == total_before
    # particles keep their kind, and fixed particles stay where they are, to the bit
    assert np.array_equal(particles.kind, kind_before)
    assert particles.x[~fl].tobytes() == x_before[~fl].tobytes()


# ---------------------------------------------------------------------------------------------
# 3. Equation of state
# ---------------------------------------------------------------------------------------------


def test_tait_round_trip_and_constants():
    b = tait_b(RHO0, C0, GAMMA)
    assert b == RHO0 * C0 * C0 / GAMMA  # B = rho0 c0^2 / gamma, the same operations
    assert b == pytest.approx(57142.857142857145, rel=1e-15)  # 1000 * 400 / 7 by hand
    paper_b = 0.85e5
    for bb in (b, paper_b):
        assert tait_pressure(RHO0, RHO0, bb, GAMMA) == 0.0
        for rho in np.linspace(0.5, 2.0, 61) * RHO0:
            p = tait_pressure(float(rho), RHO0, bb, GAMMA)
            # p = B (x^7 - 1) and back: the subtraction and the power lose a few ulps of rho
            # (x^7 - 1 keeps ~16 digits of x^7 when x^7 >= 1/2); 1e-12 leaves three decades.
            assert tait_density(p, RHO0, bb, GAMMA) == pytest.approx(rho, rel=1e-12)
    # dp/drho at rho0 = gamma B / rho0 = c0^2: central difference with step 1e-4 rho0 has a
    # truncation error (gamma-1)(gamma-2)/6 * 1e-8 = 5e-8 relative; 1e-6 tolerance.
    d = 1e-4 * RHO0
    slope = (tait_pressure(RHO0 + d, RHO0, b, GAMMA) - tait_pressure(RHO0 - d, RHO0, b, GAMMA)) / (2 * d)
    assert slope == pytest.approx(C0 * C0, rel=1e-6)
    # the paper's dam break: B = 0.85e5 Pa, so c0 = sqrt(7 * 0.85e5 / 1000) = sqrt(595) = 24.39 m/s
    assert tait_c0(RHO0, paper_b, GAMMA) == pytest.approx(24.392621835300936, rel=1e-14)
    assert tait_b(RHO0, tait_c0(RHO0, paper_b, GAMMA), GAMMA) == pytest.approx(paper_b, rel=1e-14)


@pytest.mark.parametrize("preset", ["paper", "modern"])
def test_dambreak_uses_the_papers_tait_constant(preset):
    case = sphlab.load_case("dambreak", overrides={"preset": preset, "geometry.dx": 0.114 / 8})
    prm = case.scheme.params
    assert prm.b == 0.85e5
    assert prm.c0 == pytest.approx(math.sqrt(595.0), rel=1e-14)
    assert prm.rho0 == 1000.0 and prm.gamma == 7.0
    # the initial state is on the equation of state (Tait-hydrostatic column): 1e-12 as above
    fl = case.particles.kind == FLUID
    rho = case.particles.rho[fl]
    np.testing.assert_allclose(tait_density.py_func(case.particles.p[fl], 1000.0, 0.85e5, 7.0), rho, rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# 4. CSPM near a straight edge
# ---------------------------------------------------------------------------------------------


def edge_block(seed=7):
    """20 x 12 perturbed lattice above the straight edge y = 0, volumes +-10 %."""
    x = lattice(20, 12, jitter=0.1, seed=seed)
    volume = DX * DX * np.random.default_rng(seed).uniform(0.9, 1.1, len(x))
    return x, volume


def near_edge_masks(x, radius):
    """Particles within one support of the edge y = 0 (away from the side edges), and the first row."""
    away_from_sides = (x[:, 0] > x[:, 0].min() + radius) & (x[:, 0] < x[:, 0].max() - radius)
    within_support = (x[:, 1] < radius) & away_from_sides
    first_row = (x[:, 1] < DX) & away_from_sides
    return within_support, first_row


# CSPM is exact for constants (zeroth order) and linear fields (first order) whatever the
# particle arrangement; what is left is the round-off of sums of ~20 terms and of the 2 x 2
# inverse of a moment matrix with condition number below ~10 here: ~1e-14. The bound 1e-10
# leaves four decades and is still ten decades below the plain-sum errors (>1e-2) it is set
# against.
CSPM_RTOL = 1e-10


def test_cspm_reference_functions_exact_near_edge():
    kernel = get_kernel(CUBIC)
    h, radius = make_model(CUBIC).smoothing
    x, volume = edge_block()
    rho_c = 1003.0
    m = rho_c * volume
    grad = np.array([3.0e3, -7.0e3])
    f = 500.0 + x @ grad
    start, index = neighbour_lists(x, radius, "direct")
    within, first_row = near_edge_masks(x, radius)
    assert first_row.sum() >= 10
    w = vectorised(kernel.w)
    dwdr = vectorised(kernel.dwdr)
    for a in np.flatnonzero(within):
        nb = np.append(index[start[a]:start[a + 1]], a)  # the particle itself is in the sums
        rho_s = shepard_density(x, m, volume, h, kernel.w, a, nb)
        assert rho_s == pytest.approx(rho_c, rel=CSPM_RTOL)
        g = np.array(cspm_gradient(x, f, volume, h, kernel.w, kernel.dwdr, a, nb))
        np.testing.assert_allclose(g, grad, rtol=0, atol=CSPM_RTOL * np.abs(grad).max())
        if first_row[a]:
            # the plain SPH sums err at the edge by more than 1 %: the correction matters
            r_vec = x[a] - x[nb]
            r = np.hypot(r_vec[:, 0], r_vec[:, 1])
            plain_rho = np.sum(m[nb] * w(r, h))
            assert abs(plain_rho / rho_c - 1.0) > 0.01
            gw = (dwdr(r, h) / np.maximum(r, 1e-12 * h))[:, None] * r_vec
            plain_grad = (volume[nb] * (f[nb] - f[a])) @ gw
            assert np.abs(plain_grad - grad).max() > 0.01 * np.abs(grad).max()


def test_compiled_cspm_density_and_pressure_gradient_exact_near_edge():
    """The boundary pass (shepard, rho_cspm, cspm_inv) and the CSPM pressure gradient of the rates
    pass, through WeaklyCompressible.evaluate, against the plain sums that they correct."""
    kernel = get_kernel(CUBIC)
    prm = make_model(CUBIC, cspm=CSPM(True, True, 2.0))
    h, radius = prm.smoothing
    x, volume = edge_block(seed=8)
    within, first_row = near_edge_masks(x, radius)
    a_pair, b_pair = pairs_within_support(x, radius)
    r_vec = x[a_pair] - x[b_pair]
    r = np.hypot(r_vec[:, 0], r_vec[:, 1])
    w_ab = vectorised(kernel.w)(r, h)
    gw = (vectorised(kernel.dwdr)(r, h) / r)[:, None] * r_vec
    w0 = kernel.w(0.0, h)
    v = np.zeros_like(x)

    # constant density: the CSPM density reproduces it, the plain sum does not
    rho_c = 1003.0
    m = rho_c * volume
    rho = np.full(len(x), rho_c)
    _, acc, _, particles, sums = rate_evaluation(CUBIC, prm, x, v, rho, m)
    rho_after = particles.rho
    shepard, rho_cspm, cspm_inv = sums["shepard"], sums["rho_cspm"], sums["cspm_inv"]
    shepard_np = np.bincount(a_pair, volume[b_pair] * w_ab, len(x)) + volume * w0
    np.testing.assert_allclose(shepard, shepard_np, rtol=1e-12)  # the same sum, another order
    np.testing.assert_allclose(rho_cspm[within], rho_c, rtol=CSPM_RTOL)
    np.testing.assert_allclose(rho_after[within], rho_c, rtol=CSPM_RTOL)  # cspm_density applies it
    plain_rho = np.bincount(a_pair, m[b_pair] * w_ab, len(x)) + m * w0
    assert np.all(np.abs(plain_rho[first_row] / rho_c - 1.0) > 0.01)
    # uniform pressure: the corrected gradient of the constant is zero. The CSPM density differs
    # from rho_c by round-off, and the Tait pressure of it by ~gamma * 1e-16 * B = 1e-10 Pa, a
    # gradient of ~1e-8 Pa/m; against p_c / (rho_c dx) = 1.2e2 m/s^2, the size of the plain
    # force at the edge, that is ~1e-13: 1e-10 of it is the bound.
    p_c = tait_pressure(rho_c, RHO0, prm.eos.b, GAMMA)
    assert np.abs(acc[within]).max() < CSPM_RTOL * p_c / (rho_c * DX)

    # cspm_inv is the inverse of the moment matrix M_ij = sum_b V_b d_i W_ab (x_b - x_a)_j
    moments = np.zeros((len(x), 2, 2))
    np.add.at(moments, a_pair, volume[b_pair][:, None, None] * gw[:, :, None] * (-r_vec)[:, None, :])
    product = cspm_inv.reshape(-1, 2, 2) @ moments
    np.testing.assert_allclose(product[within], np.broadcast_to(np.eye(2), product[within].shape),
                               rtol=0, atol=CSPM_RTOL)

    # linear pressure: the CSPM pressure gradient is exact, the plain symmetric form errs
    grad = np.array([3.0e3, -7.0e3])
    p_lin = 500.0 + x @ grad
    rho = tait_density.py_func(p_lin, RHO0, prm.eos.b, GAMMA)
    m = rho * volume
    linear = prm._replace(cspm=CSPM(False, True, 2.0))  # Shepard would smooth the linear density
    _, acc, _, particles, _ = rate_evaluation(CUBIC, linear, x, v, rho, m)
    p, rho_after = particles.p, particles.rho
    # the Tait round trip leaves ~1e-16 B = 1e-11 Pa of noise on p: 1e-12 of the gradient over dx
    np.testing.assert_allclose(p, p_lin, rtol=0, atol=1e-9)
    expected = -grad[None, :] / rho_after[:, None]
    scale = np.abs(grad).max() / rho_after.min()
    np.testing.assert_allclose(acc[within], expected[within], rtol=0, atol=CSPM_RTOL * scale)
    _, acc_plain, _, _, _ = rate_evaluation(CUBIC, prm._replace(cspm=CSPM(False, False, 2.0)), x, v, rho, m)
    err = np.abs(acc_plain - expected).max(axis=1)
    assert np.all(err[first_row] > 0.01 * scale)


# ---------------------------------------------------------------------------------------------
# 5. Time step
# ---------------------------------------------------------------------------------------------


def test_stable_step_hand_computed():
    """dt = min(cfl h / (c0 + max|v|), 0.25 sqrt(h / max|a|), 0.125 h^2 rho0 / mu) over the fluid.
    The expected values are worked out by hand in the comments; the code does the same few
    operations, so they agree to a few ulps (rel 1e-14)."""
    prm = FluidParams.of(make_model(CUBIC))  # h = 2.4 DX / 2 = 0.012 m, c0 = 20 m/s, cfl = 0.25, rho0 = 1000, mu = 1e-3
    assert prm.h == pytest.approx(0.012, rel=1e-15)
    kind = np.array([FLUID, FLUID, VIRTUAL], dtype=np.int8)
    # max|v| over the fluid = 5 (a 3-4-5 triangle); the virtual particle's 100 m/s and 1e9 m/s^2
    # are ignored. Acoustic 0.25 * 0.012 / (20 + 5) = 1.2e-4 s; force 0.25 sqrt(0.012 / 2) =
    # 1.94e-2 s; viscous 0.125 * 0.012^2 * 1000 / 1e-3 = 18 s.
    v = np.array([[3.0, 4.0], [1.0, 0.0], [100.0, 0.0]])
    acc = np.array([[0.0, 1.0], [0.0, -2.0], [1e9, 0.0]])
    assert stable_step(v, acc, kind, prm, prm.mu) == pytest.approx(1.2e-4, rel=1e-14)
    rest = np.zeros_like(v)
    # at rest, |a| = 500 (3-4-5 again): acoustic 0.003 / 20 = 1.5e-4 s < force 0.25 sqrt(2.4e-5) = 1.22e-3 s
    acc[1] = [300.0, 400.0]
    assert stable_step(rest, acc, kind, prm, prm.mu) == pytest.approx(1.5e-4, rel=1e-14)
    # |a| = 1e6: force 0.25 sqrt(1.2e-8) = 0.25 * 1.0954451e-4 = 2.7386128e-5 s
    acc[1] = [0.0, 1.0e6]
    assert stable_step(rest, acc, kind, prm, prm.mu) == pytest.approx(2.7386127875258307e-05, rel=1e-14)
    # no acceleration at all (no force limit); viscous 0.125 * 1.44e-4 * 1000 / mu:
    # mu = 1e3 Pa s -> 1.8e-5 s (it binds); mu = 10 Pa s -> 1.8e-3 s (acoustic 1.5e-4 s binds)
    acc[:] = 0.0
    assert stable_step(rest, acc, kind, prm, 1.0e3) == pytest.approx(1.8e-5, rel=1e-14)
    assert stable_step(rest, acc, kind, prm, 10.0) == pytest.approx(1.5e-4, rel=1e-14)


def test_scheme_stable_dt_hand_computed():
    domain = (np.zeros(2), np.ones(2))
    kernel = get_kernel(CUBIC)
    prm = make_model(CUBIC, gravity=(0.0, -9.81))
    # acoustic 0.25 * 0.012 / (20 + 2) = 1.3636...e-4 s; gravity 0.25 sqrt(0.012/9.81) = 8.74e-3 s;
    # viscous 18 s
    s = WeaklyCompressible(kernel=kernel, model=prm, domain=domain, v_expected=2.0)
    assert s.stable_dt() == pytest.approx(0.003 / 22.0, rel=1e-14)
    # gravity dominates at |g| = 1e5 m/s^2: 0.25 sqrt(1.2e-7) = 8.660254e-5 s
    s = WeaklyCompressible(kernel=kernel, model=prm._replace(gravity=(6.0e4, -8.0e4)), domain=domain)
    assert s.stable_dt() == pytest.approx(8.660254037844386e-05, rel=1e-14)
    # viscous dominates at mu = 1e3 Pa s: 1.8e-5 s
    s = WeaklyCompressible(kernel=kernel, model=prm._replace(laminar_viscosity=LaminarViscosity(1.0e3)),
                           domain=domain)
    assert s.stable_dt() == pytest.approx(1.8e-5, rel=1e-14)


# ---------------------------------------------------------------------------------------------
# 6. A uniform lattice at rest: no interior force
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kernel_name", KERNEL_NAMES)
def test_uniform_lattice_at_rest_has_no_interior_force(kernel_name):
    """Uniform density (so uniform pressure), zero velocity, no gravity, on a square lattice:
    every interior particle has its neighbours in +- pairs, whose pressure forces cancel."""
    prm = make_model(kernel_name, density_diffusion=diffusion("molteni_colagrossi"))
    x = lattice(21, 21, origin=(0.3, 0.7))  # an offset origin: coordinates with round-off
    n = len(x)
    rho = np.full(n, 1.005 * RHO0)  # p = B (1.005^7 - 1) = 2.03e3 Pa
    m = rho * DX * DX
    drho, acc, de, particles, _ = rate_evaluation(kernel_name, prm, x, np.zeros_like(x), rho, m)
    p = particles.p
    lo, hi = x.min(axis=0), x.max(axis=0)
    radius = prm.smoothing.support_radius
    interior = np.all((x > lo + radius + 0.5 * DX) & (x < hi - radius - 0.5 * DX), axis=1)
    assert interior.sum() >= 49
    # the size of one particle's pressure terms, sum_b |m_b 2 p / rho^2 grad W_ab|
    a0 = np.flatnonzero(interior)[0]
    r = np.hypot(*(x[a0] - x).T)
    scale = np.sum(m * 2.0 * p[0] / rho[0] ** 2 * np.abs(vectorised(get_kernel(kernel_name).dwdr)(r, prm.smoothing.h)))
    assert scale > 1.0
    # The +- pairs differ only by the round-off of the coordinates, ~1e-16 * 1 m / dx = 1e-14 of
    # a term; summed over ~20 neighbours: <1e-12 of the scale. 1e-10: two decades of margin.
    assert np.abs(acc[interior]).max() < 1e-10 * scale
    # at rest with uniform density every rate of density and energy is zero, to the bit
    # (v_ab = 0 and rho_a - rho_b = 0 exactly)
    assert np.all(drho == 0.0) and np.all(de == 0.0)
    # the truncated kernel at the bottom edge pushes the bottom row outwards (p > 0): the same
    # sums are far from zero where the pairs do not cancel
    bottom = (x[:, 1] < lo[1] + 0.5 * DX) & (x[:, 0] > lo[0] + radius) & (x[:, 0] < hi[0] - radius)
    assert np.all(acc[bottom, 1] < -1e-2 * scale)


# ---------------------------------------------------------------------------------------------
# 7. Collision walls, free-surface detection, the CSPM fallback
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("restitution", [0.0, 0.3, 0.8, 1.0])
def test_collision_wall_reflects_with_restitution(restitution):
    """A fluid particle found behind a collision plane (distance d < 0) comes back to -e d, and
    its normal velocity v_n < 0 becomes -e v_n; the tangential parts are unchanged. Particles in
    front of the plane, particles already moving away (v_n >= 0: only the position is mirrored)
    and non-fluid particles keep their velocity."""
    rng = np.random.default_rng(9)
    normal = np.array([-0.6, 0.8])  # a tilted plane through (0.5, 0.1), unit inward normal
    tangent = np.array([0.8, 0.6])
    plane = np.array([[0.5, 0.1, *normal]])
    # 20 fluid particles behind the plane moving in, 20 behind it moving out, 10 in front of it
    # (the last 3 of them virtual), and one virtual particle behind it moving in
    d = np.concatenate([-rng.uniform(1e-4, 5e-3, 40), rng.uniform(1e-4, 5e-3, 10), [-1e-3]])
    vn = np.concatenate([-rng.uniform(0.1, 2.0, 20), rng.uniform(0.0, 2.0, 20), rng.normal(0, 1, 10), [-1.0]])
    kind = np.full(len(d), FLUID, dtype=np.int8)
    kind[-4:] = VIRTUAL
    s = rng.uniform(-0.2, 0.2, len(d))
    vt = rng.normal(0.0, 1.0, len(d))
    x = plane[0, :2] + d[:, None] * normal + s[:, None] * tangent
    v = vn[:, None] * normal + vt[:, None] * tangent
    behind = (d < 0) & (kind == FLUID)
    approaching = behind & (vn < 0)
    assert behind.sum() == 40 and approaching.sum() == 20
    x1, v1 = x.copy(), v.copy()
    reflect_off_planes(x1, v1, kind, plane, float(restitution))

    e = restitution
    d1, s1 = (x1 - plane[0, :2]) @ normal, (x1 - plane[0, :2]) @ tangent
    vn1, vt1 = v1 @ normal, v1 @ tangent
    # a handful of operations on numbers of order one: 1e-12 absolute
    np.testing.assert_allclose(d1[behind], -e * d[behind], rtol=0, atol=1e-12)
    np.testing.assert_allclose(vn1[approaching], -e * vn[approaching], rtol=0, atol=1e-12)
    np.testing.assert_allclose(s1, s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vt1, vt, rtol=0, atol=1e-12)
    # moving out already, in front of the plane, or not fluid: left exactly as they were
    assert v1[~approaching].tobytes() == v[~approaching].tobytes()
    assert x1[~behind].tobytes() == x[~behind].tobytes()
    # the normal kinetic energy of an impact is scaled by e^2 (e = 1: elastic)
    assert np.sum(vn1[approaching] ** 2) == pytest.approx(e * e * np.sum(vn[approaching] ** 2), rel=1e-12, abs=1e-12)


def test_free_surface_detection_on_a_block():
    """div r = sum_b V_b (x_b - x_a) . grad W_ab is 2 (the dimension) where the support is full
    and about 1 on an edge; particles with div r below the threshold (1.5) are the free surface,
    except within a support radius of a collision plane (there the wall truncates the kernel)."""
    prm = make_model(CUBIC)
    x = lattice(24, 14, origin=(0.2, 0.3))
    n = len(x)
    rho = np.full(n, RHO0)
    particles = Particles.create(x, FLUID, rho=rho, m=RHO0 * DX * DX)
    kernel = get_kernel(CUBIC)
    radius = prm.smoothing.support_radius
    lo, hi = x.min(axis=0), x.max(axis=0)

    def detect(planes):
        scheme = WeaklyCompressible(kernel=kernel, model=prm, domain=(lo - 2 * radius, hi + 2 * radius),
                                    planes=planes)
        scheme.prepare(particles)
        scheme.detect_free_surface(particles)
        return scheme.div_r.copy(), particles.free_surface.astype(bool).copy()

    div_r, flagged = detect(np.zeros((0, 4)))
    # the same sum by numpy over all pairs (another order: 1e-12)
    a_pair, b_pair = pairs_within_support(x, radius)
    r = np.hypot(*(x[a_pair] - x[b_pair]).T)
    expected = np.bincount(a_pair, -DX * DX * r * vectorised(kernel.dwdr)(r, prm.smoothing.h), n)
    np.testing.assert_allclose(div_r, expected, rtol=1e-12, atol=1e-12)
    edge_distance = np.minimum(x - lo, hi - x).min(axis=1)
    interior = edge_distance > radius
    outer_ring = edge_distance < 0.5 * DX
    assert interior.sum() >= 100 and outer_ring.sum() == 2 * (24 + 14) - 4
    # full support: the lattice sum of -V r W'(r) approximates 2 int W dA = 2; on a lattice of
    # spacing h / 1.2 the quadrature error of the cubic spline (piecewise cubic, 21 points in
    # its support) is of order 1 %: 2 % is the bound
    np.testing.assert_allclose(div_r[interior], 2.0, rtol=0.02)
    # an edge particle sees half of its support (plus its own row): about 1, below 1.5 by a margin
    assert div_r[outer_ring].max() < 1.4
    assert np.all(flagged[outer_ring]) and not np.any(flagged[interior])
    assert np.array_equal(flagged, div_r < prm.free_surface.threshold)

    # a collision floor just below the bottom row: the particles within a support radius of it
    # are not surface particles, the others are flagged as before
    floor = np.array([[0.0, lo[1] - 0.5 * DX, 0.0, 1.0]])
    _, flagged_floor = detect(floor)
    near_floor = x[:, 1] - floor[0, 1] < radius
    assert near_floor.sum() >= 2 * 24 and not np.any(flagged_floor[near_floor])
    assert np.array_equal(flagged_floor[~near_floor], flagged[~near_floor])


def test_cspm_inverse_and_its_fallback_where_the_moments_are_ill_conditioned():
    """invert_2x2 inverts the moment matrix where it is well conditioned (trace >= 0.2 and
    4 det / trace^2 >= 0.2) and returns the identity (the plain SPH gradient) elsewhere."""
    rng = np.random.default_rng(10)
    for _ in range(200):
        # a matrix near the bulk value (the identity): well conditioned
        m = np.eye(2) + rng.uniform(-0.3, 0.3, (2, 2))
        inv = np.array(invert_2x2(*m.ravel())).reshape(2, 2)
        np.testing.assert_allclose(inv @ m, np.eye(2), rtol=0, atol=1e-13)  # 2 x 2 round-off
    identity = (1.0, 0.0, 0.0, 1.0)
    assert invert_2x2(1.0, 0.0, 0.0, 1e-3) == identity  # neighbours nearly on a line
    assert invert_2x2(1.0, 1.0, 1.0, 1.0) == identity  # singular
    assert invert_2x2(0.09, 0.0, 0.0, 0.09) == identity  # almost no neighbours (trace 0.18)
    # either side of the eigenvalue criterion: diag(1, k) has 4 det / trace^2 = 4 k / (1 + k)^2
    for k, inverted in ((0.06, True), (0.05, False)):
        ratio = 4 * k / (1 + k) ** 2
        assert (ratio > 0.2) == inverted
        assert invert_2x2(1.0, 0.0, 0.0, k) == ((1.0, 0.0, 0.0, 1.0 / k) if inverted else identity)

    # a particle whose neighbours lie on one line: M has no y-y part (det = 0). The CSPM gradient
    # falls back to the plain sum sum_b V_b (f_b - f_a) grad W_ab, finite, instead of dividing by 0.
    kernel = get_kernel(CUBIC)
    h = make_model(CUBIC).smoothing.h
    x = np.column_stack([np.arange(9) * DX, np.zeros(9)])
    volume = np.full(9, DX * DX)
    f = 500.0 + x @ np.array([3.0e3, -7.0e3])
    a, nb = 4, np.array([0, 1, 2, 3, 5, 6, 7, 8])
    g = np.array(cspm_gradient(x, f, volume, h, kernel.w, kernel.dwdr, a, nb))
    r_vec = x[a] - x[nb]
    r = np.hypot(*r_vec.T)
    plain = (volume[nb] * (f[nb] - f[a])) @ ((vectorised(kernel.dwdr)(r, h) / r)[:, None] * r_vec)
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, plain, rtol=1e-12, atol=0)


def test_sort_by_the_fluids_window_gives_the_all_pairs_rates():
    """The sort numbers only the cells near the fluid (walls beyond go to one last cell that no
    loop walks). On a dam break, whose wall particles run along a floor seven column widths long
    and up both side walls, the rates, the dummy walls' Adami pressures and the free-surface sums
    are those of the direct (all-pairs) search, to round-off: the sums run in another order
    (1e-10 of each field's scale; missing neighbours, or a wall pressure left at zero, are of
    order one)."""
    from sphlab._jit import call_with_literals
    from sphlab.schemes.wcsph import sort
    results = {}
    for search in ("grid", "direct"):
        case = sphlab.load_case("dambreak", overrides={"geometry.dx": 0.008, "neighbours.search": search})
        scheme, particles = case.scheme, case.particles
        particles.v[:] = np.random.default_rng(3).normal(0.0, 0.3, particles.v.shape) * (particles.kind == FLUID)[:, None]
        scheme.prepare(particles)
        out = scheme.evaluate(particles)
        moments = scheme.evaluate(particles, moments_only=True)
        results[search] = dict(acc=out["acc"], drho=out["drho"], p=particles.p.copy(), div_r=moments["div_r"])
        if search == "grid":  # the window is a small part of the grid
            _, _, window_nx, _ = call_with_literals(sort.sort_particles_into, (5,), scheme.own_arrays(particles),
                                                    scheme.state, scheme.work, scheme.grid_shape, scheme.params, 2,
                                                    True)
            assert window_nx < scheme.grid.nx / 3
    walls = case.particles.kind == VIRTUAL
    assert np.count_nonzero(results["direct"]["p"][walls]) > 20  # walls with water near have a pressure
    for name, values in results["direct"].items():
        scale = np.abs(values).max()
        assert scale > 0, name
        np.testing.assert_allclose(results["grid"][name], values, rtol=0, atol=1e-10 * scale, err_msg=name)


# ---------------------------------------------------------------------------------------------
# The pair lists kept over several steps (a skin)
# ---------------------------------------------------------------------------------------------


def dambreak_steps(steps: int, skin: float, chunk: int | None = None, resume_each_chunk: bool = False):
    """The coarse dam break (dx = 8 mm, 640 particles) after ``steps`` steps of the default
    integrator, with pair lists of the given skin, in calls of ``chunk`` steps; with
    ``resume_each_chunk`` every call is made by a new scheme given what a checkpoint keeps (the
    particles, ``checkpoint_state`` and ``state_arrays``). Returns (particles, last scheme,
    the builds of the pair lists, summed over the schemes)."""
    def new_scheme():
        case = sphlab.load_case("dambreak", overrides={"geometry.dx": 0.008})
        case.scheme.params = case.scheme.params._replace(skin=skin)
        case.scheme.prepare(case.particles)
        return case.scheme, case.particles
    scheme, particles = new_scheme()
    t, done, builds = 0.0, 0, 0
    while done < steps:
        n, t = scheme.advance(particles, t, 1.0, min(chunk or steps, steps - done))
        done += n
        if resume_each_chunk and done < steps:
            builds += scheme.list_builds
            state, arrays = scheme.checkpoint_state(), {k: v.copy() for k, v in scheme.state_arrays().items()}
            scheme, fresh = new_scheme()
            fresh.x[:], fresh.v[:], fresh.rho[:], fresh.p[:], fresh.e[:] = (particles.x, particles.v, particles.rho,
                                                                           particles.p, particles.e)
            particles = fresh
            scheme.restore_state(state)
            scheme.restore_arrays(arrays)
    return particles, scheme, builds + scheme.list_builds


def test_pair_lists_with_a_skin_give_the_rates_of_lists_built_every_step():
    """Lists kept while no particle has moved half the skin (default skin) against lists built
    before every evaluation (skin 0), over 600 steps of the coarse dam break, the water moving
    (the lists are built again 30 to 40 times): the same pairs are summed, in another order, so
    positions, velocities and densities agree to round-off (measured: 3e-16 m, 1e-14 m/s,
    6e-13 kg/m^3 after 600 steps). A pair within the support missing from a list (lists kept too
    long, or built too short) changes a particle's rates by a whole pair's share, ~1e-2 of them,
    and the fields by far more than the 1e-9 of their scales allowed here."""
    from sphlab.schemes.wcsph import NEIGHBOUR_SKIN
    every, _, builds_every = dambreak_steps(600, 0.0)
    kept, _, builds_kept = dambreak_steps(600, NEIGHBOUR_SKIN)
    for name, scale in (("x", 0.5), ("v", 1.0), ("rho", 1000.0)):
        np.testing.assert_allclose(getattr(kept, name), getattr(every, name), rtol=0, atol=1e-9 * scale, err_msg=name)
    assert builds_every >= 590 and 10 <= builds_kept <= 100  # the skin serves several steps, not the whole run
    fluid_moved = np.abs(kept.x - dambreak_steps(0, NEIGHBOUR_SKIN)[0].x).max()
    assert fluid_moved > NEIGHBOUR_SKIN * 0.008  # the water has moved beyond the skin since the start


def test_pair_lists_give_the_same_bits_in_split_and_resumed_calls():
    """A run whose steps are split between calls, each made by a new scheme from what a checkpoint
    keeps, gives the bits of the same steps in one call: each call builds the pair lists again from
    the positions of their latest build (``x_build`` in ``state_arrays``), so it sums the same
    pairs in the same order as the run it continues. A small skin (0.05) makes the lists be built
    again often (~120 times in 600 steps), also within the calls; calls of 37 steps end between
    builds. Without ``x_build`` the resumed calls build their lists from the current positions,
    and the last bits differ."""
    one, _, builds = dambreak_steps(600, 0.05)
    assert builds > 50
    split, _, _ = dambreak_steps(600, 0.05, chunk=37, resume_each_chunk=True)
    for name in ("x", "v", "rho", "p", "e"):
        assert getattr(split, name).tobytes() == getattr(one, name).tobytes(), name


def test_a_change_to_the_particles_between_calls_is_seen_by_the_next_call():
    """A call continues from the sorted state and the pair lists that the call before left only
    where the particles' arrays still hold what it stored (``kept_state``). A change made between
    the calls (here one fluid particle's velocity, as a user's callback might make) is sorted in
    again: the next call gives the bits of a new scheme given the changed particles and what a
    checkpoint keeps. A call that missed the change would step the stale sorted state."""
    def dambreak():
        case = sphlab.load_case("dambreak", overrides={"geometry.dx": 0.008})
        return case.scheme, case.particles
    scheme, particles = dambreak()
    scheme.prepare(particles)
    _, t = scheme.advance(particles, 0.0, 1.0, 40)
    state, arrays = scheme.checkpoint_state(), {k: v.copy() for k, v in scheme.state_arrays().items()}
    a = int(np.flatnonzero(particles.kind == FLUID)[7])
    particles.v[a, 0] += 0.05
    fresh, changed = dambreak()
    for name in ("x", "v", "rho", "p", "e"):
        getattr(changed, name)[:] = getattr(particles, name)
    scheme.advance(particles, t, 1.0, 40)
    fresh.prepare(changed)
    fresh.restore_state(state)
    fresh.restore_arrays(arrays)
    fresh.advance(changed, t, 1.0, 40)
    for name in ("x", "v", "rho", "p", "e"):
        assert getattr(particles, name).tobytes() == getattr(changed, name).tobytes(), name


def test_a_wider_skin_after_prepare_is_refused():
    """The cells are sized at ``prepare`` for the pair lists' skin: with a wider skin afterwards a
    block walk could miss pairs, so the scheme refuses to step until ``prepare`` is called again."""
    case = sphlab.load_case("dambreak", overrides={"geometry.dx": 0.008})
    scheme = case.scheme
    scheme.prepare(case.particles)
    scheme.params = scheme.params._replace(skin=2.0 * scheme.params.skin)
    with pytest.raises(RuntimeError, match="call prepare"):
        scheme.advance(case.particles, 0.0, 1.0, 1)
    scheme.prepare(case.particles)
    assert scheme.advance(case.particles, 0.0, 1.0, 1)[0] == 1


@pytest.mark.parametrize("name, overrides, dim", [
    ("dambreak", {"geometry.dx": 0.008}, 2),
    ("tank", {"geometry.dim": 3, "geometry.np": 8}, 3),
])
def test_pair_lists_hold_every_particle_within_their_radius_and_nothing_else(name, overrides, dim):
    """``build_pairs`` on a coarse case with its water jittered by up to 0.4 dx (particles all over
    their cells): each fluid particle's list is exactly the set of particles within (1 + skin)
    support radii of it (all pairs, by brute force), itself left out, and with ``skip_kind``
    without that kind, in the order of the walk over its block of cells (rows of cells by y, then
    z; within a row, cell order); no list holds an entry twice, and no two lists overlap. (Each
    list fills a room of its own, and the rooms start at 0 entries after prepare, so the lists are cut
    and filled again in wider rooms: a list cut short would miss entries, one written past its room
    would overwrite its neighbour's.)"""
    from sphlab._jit import call_with_literals
    from sphlab.neighbours import REACH
    from sphlab.schemes.wcsph import pairs as pairs_module, sort
    case = sphlab.load_case(name, overrides=overrides)
    scheme, particles = case.scheme, case.particles
    dx = case.info["dx"]
    water = particles.kind == FLUID
    particles.x[water] += np.random.default_rng(7).uniform(-0.4, 0.4, (int(water.sum()), dim)) * dx
    scheme.prepare(particles)
    scheme.evaluate(particles, moments_only=True)  # (loads the compiled kernels and their threads)
    prm, w, s = scheme.params, scheme.work, scheme.state
    n_fluid, n_wall, nx, nxy = call_with_literals(sort.sort_particles_into, (5,), scheme.own_arrays(particles), s,
                                                  w, scheme.grid_shape, prm, dim, True)
    radius = prm.support_radius * (1.0 + prm.skin)
    cell = s.cell.astype(np.int64)
    cell_y, cell_z = (cell % nxy) // nx, cell // nxy

    def walk_order(a, listed):  # (row of cells, place in the sorted state)
        row = (cell_z[listed] - cell_z[a] + REACH) * (2 * REACH + 1) + cell_y[listed] - cell_y[a]
        return listed[np.lexsort((listed, row))]

    assert n_wall > 0
    for skip_kind in (-1, VIRTUAL):
        pairs = call_with_literals(pairs_module.build_pairs, (14,), s.x, s.kind, s.cell, w.cell_start, nx, nxy,
                                   prm, skip_kind, w.fluid_list, n_fluid, w.wall_list, n_wall, w,
                                   np.zeros(0, np.uint32), dim)
        lists = [(w.pair_start[i], w.pair_end[i]) for i in range(n_fluid + n_wall)]
        assert all(0 <= lo <= hi <= len(pairs) for lo, hi in lists)
        assert all(hi <= lo_next for (_, hi), (lo_next, _) in zip(lists, lists[1:])), "lists overlap"
        for j in range(n_wall):  # a dummy wall particle's list: its fluid neighbours
            a = w.wall_list[j]
            listed = pairs[w.pair_start[n_fluid + j]:w.pair_end[n_fluid + j]].astype(np.int64)
            d2 = ((s.x - s.x[a]) ** 2).sum(axis=1)
            expected = np.flatnonzero((d2 < radius * radius) & (s.kind == FLUID))
            assert len(set(listed)) == len(listed) and set(listed) == set(expected), f"wall particle {a}"
            assert np.array_equal(listed, walk_order(a, expected)), f"wall particle {a}: order"
        for i in range(n_fluid):
            a = w.fluid_list[i]
            listed = pairs[w.pair_start[i]:w.pair_end[i]].astype(np.int64)
            d2 = ((s.x - s.x[a]) ** 2).sum(axis=1)
            expected = np.flatnonzero((d2 < radius * radius) & (np.arange(len(s.x)) != a)
                                      & (s.kind != skip_kind))
            assert len(set(listed)) == len(listed), f"particle {a} lists a particle twice"
            assert set(listed) == set(expected), f"particle {a}"
            assert np.array_equal(listed, walk_order(a, expected)), f"particle {a}: order"
