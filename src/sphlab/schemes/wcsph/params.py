"""The compiled form of the weakly compressible scheme's models, and what one compiled call is
asked for.

Numba's parallel loops take a flat tuple of scalars (a tuple inside it is refused), so the
models of a :class:`~sphlab.physics.models.FluidModel` are flattened into :class:`FluidParams`;
the optional terms a case uses become the bits of a compile-time constant (:func:`terms_of`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..._jit import jit
from ...boundaries import WALL_MODELS
from ...integrators import INTEGRATORS
from ...physics.models import FluidModel
from ...vectors import first

DENSITY_DIFFUSION = {"none": 0, "molteni_colagrossi": 1, "fourtakas": 2}

NEIGHBOUR_SKIN = 0.15
"""The skin of the fluid's pair lists, as a fraction of the kernel's support radius: each fluid
particle's list holds the particles within (1 + skin) support radii, and serves every step until
some fluid particle has moved by half the skin (Verlet 1967): no pair within the support can be
missing until then. Chosen by measurement (see docs/time_stepping.md)."""

SPARE_CELLS = 2**20  # cells of the fluid's grid beyond 16 per particle (CellGrid.for_box)
NEAR_WIDTH = 256  # candidates per block the neighbour lists hold without a wider buffer


class FluidParams(NamedTuple):
    """The models of a :class:`~sphlab.physics.models.FluidModel` flattened for the compiled loops:
    SI units, flags 0/1, the choices as the small integers of their tables. Made by :meth:`of`;
    fields as the groups name them. Gravity is (gx, gy) in 2D, (gx, gy, gz) in 3D
    (:func:`gravity`)."""

    h: float
    support_radius: float
    rho0: float
    b: float  # Tait B (Pa)
    gamma: float
    c0: float
    gx: float
    gy: float
    mu: float
    alpha: float
    beta: float
    delta: float
    delta_form: int  # DENSITY_DIFFUSION code
    cspm_density: int
    cspm_gradient: int
    cspm_threshold: float
    free_surface_zero_pressure: int
    fluid_pass: int  # 1: the fluid sums are made each evaluation (needed by CSPM, free surface)
    free_surface_threshold: float
    wall_model: int  # WALL_MODELS code
    lj_d: float
    lj_r0: float
    restitution: float
    cfl: float
    integrator: int  # INTEGRATORS code
    zero_negative_pressure: int = 0  # 1: p = max(p, 0) for the fluid (no tension)
    skin: float = 0.0  # the pair lists' skin, a fraction of the support radius (NEIGHBOUR_SKIN); set by `of`
    gz: float = 0.0

    @classmethod
    def of(cls, model: FluidModel) -> "FluidParams":
        """The compiled form of ``model`` (every number a float, every flag and choice an int,
        so that every case compiles the same specialisations)."""
        sm, eos, av, dd = model.smoothing, model.eos, model.artificial_viscosity, model.density_diffusion
        cspm, fs, walls, ts = model.cspm, model.free_surface, model.walls, model.time_stepping
        form = DENSITY_DIFFUSION[dd.form]
        g = tuple(float(c) for c in model.gravity) + (0.0,) * (3 - len(model.gravity))
        return cls(
            h=float(sm.h), support_radius=float(sm.support_radius), rho0=float(eos.rho0), b=float(eos.b),
            gamma=float(eos.gamma), c0=float(eos.c0), gx=g[0], gy=g[1], gz=g[2],
            mu=float(model.laminar_viscosity.mu), alpha=float(av.alpha), beta=float(av.beta),
            delta=float(dd.delta) if form else 0.0, delta_form=form, cspm_density=int(cspm.density),
            cspm_gradient=int(cspm.gradient), cspm_threshold=float(cspm.threshold),
            free_surface_zero_pressure=int(fs.zero_pressure),
            fluid_pass=int(cspm.density or cspm.gradient or fs.zero_pressure),
            free_surface_threshold=float(fs.threshold), wall_model=WALL_MODELS[walls.model],
            lj_d=float(walls.lj_d), lj_r0=float(walls.lj_r0), restitution=float(walls.restitution),
            cfl=float(ts.cfl), integrator=INTEGRATORS[ts.integrator],
            zero_negative_pressure=int(eos.negative_pressure == "zero"), skin=NEIGHBOUR_SKIN)


@jit(inline=True)
def gravity(prm, dim):
    """The gravity vector g of ``dim`` components (m/s^2)."""
    return first(dim, prm.gx, prm.gy, prm.gz)


TERM_LENNARD_JONES = 1
TERM_VISCOSITY = 2
TERM_DENSITY_DIFFUSION = 4
TERM_CSPM = 8


def terms_of(prm: FluidParams, has_walls: bool) -> int:
    """The optional terms of the rates pass a case uses, as bits of a compile-time constant:
    Lennard-Jones walls (if there are WALL particles), laminar viscosity (mu > 0), density
    diffusion, the CSPM pressure gradient."""
    return ((TERM_LENNARD_JONES if has_walls else 0) | (TERM_VISCOSITY if prm.mu > 0.0 else 0)
            | (TERM_DENSITY_DIFFUSION if prm.delta_form != 0 else 0) | (TERM_CSPM if prm.cspm_gradient else 0))


class GridShape(NamedTuple):
    """The cell grid's geometry: the corner of its first cell (m), the cell size (m), the counts
    of cells along each axis (``nz`` = 1 in 2D)."""

    origin: np.ndarray
    cell_size: float
    nx: int
    ny: int
    nz: int


class Span(NamedTuple):
    """What one compiled call is asked for: from ``t0`` up to ``max_steps`` steps or to ``t_stop``
    (s), or to the first step that reaches ``t_reach`` (s, no step cut for it), with the step
    ``dt_fixed`` (0: the CFL step); ``rates_ready``: the latest rates are those
    of the state (the predictor-corrector reuses them); ``moments_only``: no step, the free-surface
    indicator and flags of the state as it is (a snapshot's fields)."""

    t0: float
    t_stop: float
    max_steps: int
    dt_fixed: float
    rates_ready: bool
    moments_only: bool = False
    t_reach: float = np.inf
