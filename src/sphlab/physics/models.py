"""The models of the weakly compressible scheme as small named parameter groups, one per model,
each with its source (SI units; a choice is a name, never an integer code).

:class:`FluidModel` holds one of each. The compiled loops take them flattened into one tuple of
scalars (:class:`sphlab.schemes.wcsph.FluidParams`, made by ``FluidParams.of(model)``): Numba's
parallel loops accept a flat tuple of numbers, not a tuple of tuples.
"""

from __future__ import annotations

from typing import NamedTuple


class Smoothing(NamedTuple):
    """The kernel's smoothing length h and its support radius (m), paper eq. (2)."""

    h: float
    support_radius: float


class TaitEOS(NamedTuple):
    """Tait equation of state p = B ((rho / rho0)^gamma - 1) (paper eqs. 19-20), reference
    density ``rho0`` (kg/m^3), ``b`` = B (Pa), speed of sound ``c0`` (m/s).
    ``negative_pressure``: "keep" the tensile pressure, or "zero" it (water without tension)."""

    rho0: float
    b: float
    gamma: float
    c0: float
    negative_pressure: str = "keep"


class ArtificialViscosity(NamedTuple):
    """Monaghan's artificial viscosity Pi_ab (Monaghan 1992, paper eq. 8)."""

    alpha: float
    beta: float = 0.0


class LaminarViscosity(NamedTuple):
    """Laminar viscosity of Morris, Fox & Zhu (1997); ``mu`` the dynamic viscosity (Pa s), 0: inviscid."""

    mu: float = 0.0


class DensityDiffusion(NamedTuple):
    """Density diffusion (delta-SPH) in the continuity equation: ``form`` "none",
    "molteni_colagrossi" (Molteni & Colagrossi 2009) or "fourtakas" (Fourtakas et al. 2019),
    with the coefficient ``delta``."""

    form: str = "none"
    delta: float = 0.0


class CSPM(NamedTuple):
    """Corrective smoothed particle method (Chen, Beraun & Carney 1999): the corrected density
    (eq. 12) and pressure gradient; the gradient is corrected where sum_b V_b W_ab < ``threshold``."""

    density: bool = False
    gradient: bool = False
    threshold: float = 0.95


class FreeSurface(NamedTuple):
    """Free-surface particles where div r < ``threshold`` (2 in the bulk in 2D; Lee et al. 2008),
    with the paper's p = 0 there if ``zero_pressure``."""

    zero_pressure: bool = False
    threshold: float = 1.5


class Walls(NamedTuple):
    """The walls: the dummy-particle ``model`` ("adami": Adami, Hu & Adams 2012, or "fixed": the
    paper's), the Lennard-Jones repulsion of Liu & Liu (2003, eq. 4.93) of strength ``lj_d``
    (m^2/s^2) within ``lj_r0`` (m), and the ``restitution`` coefficient of collision walls."""

    model: str = "adami"
    lj_d: float = 1.0
    lj_r0: float = 0.0
    restitution: float = 1.0


class TimeStepping(NamedTuple):
    """The time ``integrator`` (:data:`sphlab.integrators.INTEGRATORS`) and the Courant number
    ``cfl`` of the acoustic limit dt = cfl h / (c0 + max|v|) (Monaghan 1992)."""

    integrator: str = "predictor_corrector"
    cfl: float = 0.4


class FluidModel(NamedTuple):
    """Every model of one weakly compressible run; ``gravity`` (gx, gy) in 2D, (gx, gy, gz) in 3D, in m/s^2 (zero in the
    modified-pressure form, where it is in the pressure, paper eq. 15)."""

    smoothing: Smoothing
    eos: TaitEOS
    gravity: tuple[float, ...]
    artificial_viscosity: ArtificialViscosity
    laminar_viscosity: LaminarViscosity
    density_diffusion: DensityDiffusion
    cspm: CSPM
    free_surface: FreeSurface
    walls: Walls
    time_stepping: TimeStepping
