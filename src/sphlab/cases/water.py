"""Parameters and set-up shared by the fluid cases (tank, dam break)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..boundaries import WALL_MODELS, wall_layers, wall_line
from ..config import CaseError, Param
from ..integrators import INTEGRATORS
from ..physics.free_surface import THRESHOLD as FREE_SURFACE_THRESHOLD
from ..schemes.wcsph import DENSITY_DIFFUSION
from ..kernels import get_kernel
from ..particles import VIRTUAL, WALL
from ..physics.eos import tait_b, tait_c0
from ..physics.models import (CSPM, ArtificialViscosity, DensityDiffusion, FluidModel, FreeSurface,
                              LaminarViscosity, Smoothing, TaitEOS, TimeStepping, Walls)

FLUID_INTEGRATOR = Param("predictor_corrector", "Time integrator (the predictor-corrector: second order, one rate "
                         "evaluation per step).", choices=tuple(INTEGRATORS))
"""``time.integrator`` of the fluid cases (every integrator of :data:`sphlab.integrators.INTEGRATORS`)."""

FLUID_SCHEMA: dict[str, Param] = {
    "physics.rho0": Param(1000.0, "Reference density.", low=0.0, low_open=True, unit="kg/m^3"),
    "physics.gamma": Param(7.0, "Tait exponent gamma (paper eq. 19).", low=1.0),
    "physics.c0": Param("auto", 'Reference speed of sound; "auto": 10 sqrt(g H) (the tank) or from B.',
                        kind="float_or_auto", low=0.0, low_open=True, unit="m/s"),
    "physics.B": Param("auto", 'Tait constant B (paper eq. 20); "auto": rho0 c0^2 / gamma.',
                       kind="float_or_auto", low=0.0, low_open=True, unit="Pa"),
    "physics.nu": Param(1.0e-6, "Kinematic viscosity (laminar, Morris 1997); 0 = inviscid.", low=0.0, unit="m^2/s"),
    "physics.gravity": Param(9.81, "Gravitational acceleration, downwards.", low=0.0, unit="m/s^2"),
    "physics.support_dx": Param("auto", 'Kernel support radius in units of dx; "auto": h = 1.2 dx (1.3 dx in the '
                                'dam break) for the kernels of support 2h or 3h (cubic spline 2.4 dx, 21 neighbours on '
                                'a square lattice; quintic spline 3.6 dx), 2.4 dx for Lucy\'s kernel (support h); in 3D '
                                'h = dx (quintic spline 3 dx) and 2 dx for the others.',
                                kind="float_or_auto", low=1.0, high=6.0),
    "physics.artificial_viscosity.alpha": Param(0.05, "Monaghan artificial viscosity alpha (paper eq. 8).", low=0.0),
    "physics.artificial_viscosity.beta": Param(0.0, "Monaghan artificial viscosity beta (paper eq. 8).", low=0.0),
    "physics.density_diffusion": Param("fourtakas", "Density diffusion (delta-SPH) form.",
                                       choices=tuple(DENSITY_DIFFUSION)),
    "physics.density_diffusion_delta": Param(0.1, "Density diffusion coefficient delta.", low=0.0),
    "physics.cspm": Param(False, "CSPM correction of density and pressure gradient (Chen et al. 1999)."),
    "physics.cspm_threshold": Param(0.95, "CSPM pressure gradient where sum_b V_b W_ab is below this.",
                                    low=0.0, high=2.0),
    "free_surface.zero_pressure": Param(False, "Set p = 0 on detected free-surface particles (the paper's)."),
    "free_surface.threshold": Param(1.5, "Free surface where div r < threshold (2 in the bulk; Lee et al. 2008).",
                                    low=0.0, high=2.0),
    "physics.negative_pressure": Param("keep", 'Negative (tensile) fluid pressure: "keep" it, or set it to '
                                       '"zero" (water without tension; keeps a surge front from tearing '
                                       'apart where collision walls truncate the kernel).', choices=("keep", "zero")),
    "boundary.type": Param("particles", "Wall model: dummy particles, collision planes or Lennard-Jones.",
                           choices=("particles", "collision", "lennard_jones")),
    "boundary.wall_model": Param("adami", 'Dummy particle pressure: "adami" (Adami et al. 2012) or "fixed" (the paper\'s).',
                                 choices=tuple(WALL_MODELS)),
    "boundary.layers": Param(3, "Layers of dummy wall particles.", low=1, high=10),
    "boundary.restitution": Param(1.0, "Restitution coefficient of collision walls.", low=0.0, high=1.0),
    "boundary.lj_strength": Param("auto", 'Lennard-Jones D (m^2/s^2); "auto": 5 g H (Liu & Liu 2003).',
                                  kind="float_or_auto", low=0.0, low_open=True),
    "boundary.lj_r0": Param("auto", 'Lennard-Jones cut-off radius r0 (m); "auto": dx/2, the initial distance of '
                            'the first fluid row from the wall line.', kind="float_or_auto", low=0.0, low_open=True,
                            unit="m"),
    "boundary.lj_fill": Param("dummy", 'With Lennard-Jones walls: "dummy": boundary.layers rows of dummy particles '
                              '(boundary.wall_model) outside the wall line fill the kernel support (the type II '
                              'virtual particles of Liu & Liu 2003); "none": the repulsive row alone, the kernel '
                              'stays truncated at the wall.', choices=("dummy", "none")),
    "time.cfl": Param(0.4, "Courant number of the acoustic time-step limit (0.4: measured with the predictor-"
                      "corrector on the dam break and the tank, see docs/time_stepping.md).",
                      low=0.0, low_open=True, high=1.0),
    "check.density_band": Param(0.3, "Divergence when a fluid density leaves rho0 (1 +- this).", low=0.0,
                                low_open=True, high=10.0),
}


def eos_constants(params: dict[str, Any], height: float) -> tuple[float, float]:
    """(c0, B) from the parameters: B given directly (as the paper does) wins; else c0 (or 10 sqrt(g H))."""
    rho0, gamma, g = params["physics.rho0"], params["physics.gamma"], params["physics.gravity"]
    if params["physics.B"] != "auto":
        b = params["physics.B"]
        return tait_c0(rho0, b, gamma), b
    c0 = params["physics.c0"]
    if c0 == "auto":
        c0 = 10.0 * math.sqrt(max(g, 1e-12) * height)
    return c0, tait_b(rho0, c0, gamma)


AUTO_KERNEL = {2: "cubic_spline", 3: "quintic_spline"}
"""The kernel of ``physics.kernel = "auto"`` per dimension: the paper's cubic spline in 2D; in 3D
the quintic spline at h = dx (:func:`support_dx`), because water at rest on a cubic lattice does
not stay at rest with the cubic spline in 3D at any support tried (docs/tank.md)."""


def kernel_name(params: dict[str, Any], dim: int) -> str:
    """The case's kernel: ``physics.kernel``, or for "auto" :data:`AUTO_KERNEL` of ``dim``."""
    name = params["physics.kernel"]
    return AUTO_KERNEL[dim] if name == "auto" else name


def support_dx(params: dict[str, Any], kernel, h_over_dx: float, dim: int = 2) -> float:
    """Support radius in units of dx: the case value, or for "auto" h = h_over_dx dx for kernels of
    support 2h or more (the quintic spline at h = 0.8 dx, the same 2.4 dx support as the cubic,
    lets the tank's free surface lift off within 1 s; at h = 1.2 dx it holds), and a support of
    2 h_over_dx dx for Lucy's kernel (support h). In 3D, "auto" is h = dx (the quintic spline's
    support 3 dx, as Morris, Fox & Zhu 1997 use it; a support of 2 dx for the kernels of support
    h or 2h): the 3D tank holds still there, and less so with a wider support (docs/tank.md)."""
    value = params["physics.support_dx"]
    if value != "auto":
        return float(value)
    if dim == 3:
        return max(kernel.support, 2.0)
    return h_over_dx * max(kernel.support, 2.0)


def lennard_jones_strength(params: dict[str, Any], height: float) -> float:
    """D of the repulsive wall force (Liu & Liu 2003, eq. 4.93), m^2/s^2: the case value, or for
    "auto" D = 5 g H (Liu & Liu 2003, section 4.4.2, for water of depth H). D is of the order of
    the square of the largest speed, 2 g H in a free fall from H: the work of the force between
    r0 and r, D [((r0/r)^12 - 1)/12 - ((r0/r)^4 - 1)/4], equals v^2/2 = g H at r = 0.86 r0, so
    a particle arriving at that speed is stopped within 14 % of r0 of the wall particle."""
    value = params["boundary.lj_strength"]
    return 5.0 * params["physics.gravity"] * height if value == "auto" else float(value)


def lennard_jones_radius(params: dict[str, Any], dx: float) -> float:
    """Cut-off r0 of the repulsive wall force, m: the case value, or for "auto" dx/2, the
    distance from the wall line at which the fluid lattice starts (its first row at dx/2). The
    force then vanishes on the initial state and acts only on a particle that comes closer to a
    wall particle than the fluid's own spacing to the wall; the shear-cavity example of Liu &
    Liu's code (2003) uses the same r0 = dx/2, with boundary particles dx/2 apart on the wall. A
    larger r0 (the former r0 = dx) pushes the first row with D [2^12 - 2^4] / (dx/2) from the
    start: 2e7 m/s^2 in the tank (dx = 2 cm, H = 1 m)."""
    value = params["boundary.lj_r0"]
    return 0.5 * dx if value == "auto" else float(value)


def fluid_model(params: dict[str, Any], *, dx: float, height: float, gravity: float,
                h_over_dx: float = 1.2, dim: int = 2) -> tuple[FluidModel, Any]:
    """The models (:class:`~sphlab.physics.models.FluidModel`) and the kernel of a fluid case of
    particle spacing dx and water height H, from its parameters, in ``dim`` dimensions (gravity
    along the last axis; the free-surface threshold, given for 2D, scaled to 3D as Lee et al.
    (2008) set it: 1.5 of the bulk's 2 in 2D, 2.4 of 3 in 3D)."""
    kernel = get_kernel(kernel_name(params, dim))
    h = support_dx(params, kernel, h_over_dx, dim) * dx / kernel.support
    c0, b = eos_constants(params, height)
    rho0 = params["physics.rho0"]
    model = FluidModel(
        smoothing=Smoothing(h, kernel.radius(h)),
        eos=TaitEOS(rho0, b, params["physics.gamma"], c0, params["physics.negative_pressure"]),
        gravity=(0.0,) * (dim - 1) + (-gravity,),
        artificial_viscosity=ArtificialViscosity(params["physics.artificial_viscosity.alpha"],
                                                 params["physics.artificial_viscosity.beta"]),
        laminar_viscosity=LaminarViscosity(params["physics.nu"] * rho0),
        density_diffusion=DensityDiffusion(params["physics.density_diffusion"],
                                           params["physics.density_diffusion_delta"]),
        cspm=CSPM(params["physics.cspm"], params["physics.cspm"], params["physics.cspm_threshold"]),
        free_surface=FreeSurface(params["free_surface.zero_pressure"], params["free_surface.threshold"]
                                 * (FREE_SURFACE_THRESHOLD[dim] / FREE_SURFACE_THRESHOLD[2])),
        walls=Walls(params["boundary.wall_model"], lennard_jones_strength(params, height),
                    lennard_jones_radius(params, dx), params["boundary.restitution"]),
        time_stepping=TimeStepping(params["time.integrator"], params["time.cfl"]),
    )
    return model, kernel


def box_walls(params: dict[str, Any], *, length: float, wall_height: float, dx: float, top: bool):
    """Walls of a box [0, length] x [0, wall_height] for the chosen boundary.type.

    Returns (wall particles or None, their kinds (one kind or one per particle), collision planes
    (k, 4): point and inward normal)."""
    kind = params["boundary.type"]
    planes = np.zeros((0, 4))
    layers = params["boundary.layers"]
    if kind == "particles":
        x = wall_layers(0.0, length, 0.0, wall_height, dx, layers, top=top)
        return x, VIRTUAL, planes
    if kind == "lennard_jones":
        # the wall lines where the dummy lattice of wall_layers puts them (round(length/dx) dx)
        length = round(length / dx) * dx
    planes = [(0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 1.0, 0.0), (length, 0.0, -1.0, 0.0)]
    if top:
        planes.append((0.0, wall_height, 0.0, -1.0))
    planes = np.array(planes, dtype=np.float64)
    if kind == "collision":
        return None, None, planes
    # Lennard-Jones: one row of repulsive boundary particles on each wall line, dx/2 apart (the
    # type I virtual particles of Liu & Liu 2003, section 4.4.2), behind them (boundary.lj_fill =
    # "dummy") the dummy lattice that fills the kernel support (their type II virtual particles),
    # and the collision planes as a last line of defence
    segments = [((0.0, 0.0), (length, 0.0)), ((0.0, 0.0), (0.0, wall_height)),
                ((length, 0.0), (length, wall_height))]
    if top:
        segments.append(((0.0, wall_height), (length, wall_height)))
    x = np.unique(np.round(np.vstack([wall_line(p0, p1, 0.5 * dx) for p0, p1 in segments]), 12), axis=0)
    if params["boundary.lj_fill"] == "none":
        return x, WALL, planes
    ghosts = wall_layers(0.0, length, 0.0, wall_height, dx, layers, top=top)
    kinds = np.concatenate([np.full(len(ghosts), VIRTUAL), np.full(len(x), WALL)]).astype(np.int8)
    return np.vstack([ghosts, x]), kinds, planes


def check_fluid(params: dict[str, Any]) -> None:
    if params["time.integrator"] not in INTEGRATORS:
        raise CaseError(f"time.integrator = {params['time.integrator']!r}; expected one of {', '.join(INTEGRATORS)}")
