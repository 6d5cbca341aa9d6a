"""The repulsive boundary force of Liu & Liu (2003, eq. 4.93), in 2D and 3D:

    f_ab = D [(r0 / r)^n1 - (r0 / r)^n2] r_ab / r^2   for r < r0, else 0,   n1 = 12, n2 = 4,

its value from the compiled rates against the formula, and its effect: a particle thrown at a
wall of repulsive particles turns back before reaching it, with the speed it came with (the force
is a sum of central forces, so it conserves energy).
"""

from __future__ import annotations

import numpy as np
import pytest

from sphlab.boundaries import lennard_jones_ab
from sphlab.kernels import get_kernel
from sphlab.particles import FLUID, WALL, Particles
from sphlab.physics.eos import tait_b
from sphlab.physics.models import (CSPM, ArtificialViscosity, DensityDiffusion, FluidModel, FreeSurface,
                                   LaminarViscosity, Smoothing, TaitEOS, TimeStepping, Walls)
from sphlab.schemes.wcsph import WeaklyCompressible

DX = 0.01  # m
RHO0, C0, GAMMA = 1000.0, 20.0, 7.0
D = 1.0  # m^2/s^2: the force's strength
R0 = 0.5 * DX  # m: its range, as the cases set it


def liu_liu(r: np.ndarray) -> np.ndarray:
    """The force's magnitude per unit mass (m/s^2), written from the paper's formula."""
    q = R0 / r
    return np.where(r < R0, D * (q ** 12 - q ** 4) / r, 0.0)


def model(dim: int) -> FluidModel:
    kernel = get_kernel("cubic_spline")
    h = 1.2 * DX
    return FluidModel(
        smoothing=Smoothing(h, kernel.radius(h)), eos=TaitEOS(RHO0, tait_b(RHO0, C0, GAMMA), GAMMA, C0),
        gravity=(0.0,) * dim, artificial_viscosity=ArtificialViscosity(0.0, 0.0),
        laminar_viscosity=LaminarViscosity(0.0), density_diffusion=DensityDiffusion("none", 0.1),
        cspm=CSPM(False, False, 0.95), free_surface=FreeSurface(False, 1.5), walls=Walls("adami", D, R0, 1.0),
        time_stepping=TimeStepping("symplectic", 0.25))


def wall_plane(dim: int, half_width: int = 6) -> np.ndarray:
    """Repulsive particles r0 = DX / 2 apart on the plane of last coordinate 0, around the origin,
    as the cases lay them (``sphlab.cases.water.box_walls``): every point of the plane is then
    within r0 of a wall particle (a spacing of DX would leave holes that a particle slips through,
    the centres of the squares in 3D)."""
    k = np.arange(-half_width, half_width + 1) * R0
    axes = np.meshgrid(*([k] * (dim - 1)), indexing="ij")
    return np.column_stack([a.ravel() for a in axes] + [np.zeros(axes[0].size)])


def scheme_for(x: np.ndarray, dim: int) -> WeaklyCompressible:
    margin = 4 * DX
    return WeaklyCompressible(kernel=get_kernel("cubic_spline"), model=model(dim),
                              domain=(x.min(axis=0) - margin, x.max(axis=0) + margin))


def test_the_formula_at_a_few_distances():
    r = R0 * np.array([0.5, 0.7, 0.9, 0.99, 1.0, 1.3])
    factor = np.array([lennard_jones_ab(q, D, R0) for q in r])  # multiplies r_ab
    np.testing.assert_allclose(factor * r, liu_liu(r), rtol=1e-13, atol=0.0)
    assert factor[-2:].tolist() == [0.0, 0.0]  # zero from r0 on


@pytest.mark.parametrize("dim", [2, 3])
def test_compiled_rates_give_the_force_of_one_wall_particle(dim):
    """One fluid particle near one repulsive particle, off every axis: its acceleration is the
    formula's along r_ab (no other term: no neighbour in the fluid, no gravity)."""
    direction = np.array([0.6, 0.8] if dim == 2 else [0.48, 0.6, 0.64])
    for distance in R0 * np.array([0.6, 0.8, 0.95]):
        x = np.array([np.zeros(dim), distance * direction])
        p = Particles.create(x, np.array([WALL, FLUID], np.int8), rho=RHO0, m=RHO0 * DX ** dim)
        scheme = scheme_for(x, dim)
        scheme.prepare(p)
        acc = scheme.evaluate(p)["acc"][1]
        np.testing.assert_allclose(acc, liu_liu(distance) * direction, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_particle_thrown_at_the_wall_turns_back_before_it(dim):
    v0 = 1.0  # m/s, along -z: kinetic energy 0.5 m^2/s^2 per unit mass, against a barrier that
    # rises as D (r0/r)^12 / 12 (ten times as much by r = 0.7 r0)
    start = np.zeros(dim)
    start[:-1] = 0.3 * R0  # between the wall's particles, so that several push at once
    start[-1] = 2 * R0
    wall = wall_plane(dim)
    x = np.vstack([wall, start])
    kind = np.array([WALL] * len(wall) + [FLUID], np.int8)
    v = np.zeros_like(x)
    v[-1, -1] = -v0
    p = Particles.create(x, kind, v=v, rho=RHO0, m=RHO0 * DX ** dim)
    scheme = scheme_for(x, dim)
    scheme.prepare(p)
    scheme.set_dt(1e-6)  # s: the turn takes about r0 / v0 = 5e-3 s
    lowest, closest = np.inf, np.inf  # its height above the wall, its distance to a wall particle
    for _ in range(40):
        scheme.advance(p, 0.0, 5e-4, 10**6)
        lowest = min(lowest, p.x[-1, -1])
        closest = min(closest, np.linalg.norm(wall - p.x[-1], axis=1).min())
    # it turned back above the wall, no closer to a wall particle than 0.6 r0 (the barrier of
    # one particle alone reaches 0.5 m^2/s^2 at 0.82 r0); it came back out of the force's range, moving
    # away at the speed it came with: the symplectic step conserves the energy of a smooth force
    # to O(dt^2) (1e-6 here; 1e-3 allowed)
    assert lowest > 0.0 and closest > 0.6 * R0
    assert p.x[-1, -1] > R0
    assert p.v[-1, -1] > 0
    assert np.linalg.norm(p.v[-1]) == pytest.approx(v0, rel=1e-3)
    np.testing.assert_array_equal(p.x[:-1], wall)  # the wall stays
