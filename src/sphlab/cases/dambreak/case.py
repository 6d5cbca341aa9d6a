"""Dam break: the collapse of a water column (paper section 4.3), against Martin & Moyce (1952).

A column of water, ``geometry.column_width`` wide and ``geometry.column_height`` high, stands
against the left wall of a tank with a long floor and collapses under gravity at t = 0. The surge
front x(t) along the floor and the residual height at the left wall are compared with the
measurements of Martin & Moyce (1952), scaled by Froude similarity (Z = x/a, T = n t sqrt(g/a)).

Two presets (every key stays overridable):

* ``"modern"`` (default): the predictor-corrector (second order, one rate evaluation per step)
  with a CFL step, dummy wall particles with the Adami et al. (2012) pressure, density diffusion
  (Fourtakas et al. 2019), alpha = 0.1; the column has the stated dimensions (round(a/dx)
  particles across).
* ``"paper"``: as the paper describes it: semi-implicit (symplectic) Euler, dt = 1e-5 s, collision
  walls with restitution 1.0, CSPM, free surface at zero pressure, alpha = 0.2, beta = 0, no
  density diffusion, and the paper's particle counts (36 x 36 and 36 x 71: particles on the
  lattice nodes from 0 to a, which fill 0.117 m at dx = 3.26 mm). Two settings are sphlab's own:
  negative fluid pressure is set to zero, and the density band of the divergence check is
  widened to rho0 (1 +- 0.6); without them the front tears apart near 0.1 s. Forward Euler
  (``time.integrator = "euler"``) is offered too, but it amplifies the acoustic density-velocity
  mode at a rate comparable to the damping of alpha = 0.2 at dt = 1e-5 s, which is why the preset
  uses the semi-implicit form that most SPH codes call "Euler".

Surge front: the largest x of the fluid particles within 2 dx of the floor, plus dx/2 (measured
from the left wall), counting only the body of the surge: walking along the floor from the left
wall, the front ends at the first gap wider than 2 dx between those particles (droplets thrown
ahead of the front are not the front; Martin & Moyce measured the leading edge of the water). Residual height: the largest y of the fluid particles within 2 dx of the
left wall, plus dx/2.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..base import Case, CaseDefinition, LiveCurve, LivePlot, common, schema_with
from ...config import CaseError, Param
from ...schemes.wcsph import WeaklyCompressible
from ...particles import FLUID, Particles
from ...reference import martin_moyce
from ...reference.hydrostatic import tait_density, tait_hydrostatic_pressure
from . import acceptance as validation
from . import live
from ..water import FLUID_INTEGRATOR, FLUID_SCHEMA, box_walls, fluid_model

PRESETS = {
    "modern": {},
    "paper": {
        "time.integrator": "symplectic_euler",
        "time.dt": 1e-5,
        "boundary.type": "collision",
        "boundary.restitution": 1.0,
        "physics.cspm": True,
        "physics.artificial_viscosity.alpha": 0.2,
        "physics.artificial_viscosity.beta": 0.0,
        "physics.density_diffusion": "none",
        "free_surface.zero_pressure": True,
        "geometry.count": "paper",
        # sphlab's additions, without which the paper's set-up tears apart at the surge front
        # (the collision walls truncate the kernel there, continuity lowers the density of the
        # particles running along the floor and their negative pressure pulls the front apart):
        # water takes no tension, and those low-density front particles are not a divergence.
        "physics.negative_pressure": "zero",
        "check.density_band": 0.6,
    },
}


def surge_front(x_floor: np.ndarray, dx: float) -> float:
    """Front position from the x of the fluid particles near the floor: the end of the run of
    particles, from the left wall, without a gap wider than 2 dx; plus dx/2."""
    if x_floor.size == 0:
        return float("nan")
    xs = np.sort(x_floor)
    gaps = np.flatnonzero(np.diff(xs) > 2.0 * dx)
    last = xs[gaps[0]] if gaps.size else xs[-1]
    return float(last + 0.5 * dx)


class DamBreakCase(CaseDefinition):
    name = "dambreak"
    acceptance = validation.CRITERIA
    reference_settings = validation.REFERENCE_SETTINGS
    quick_settings = validation.QUICK_SETTINGS
    description = "collapse of a 0.114 m water column against Martin & Moyce (1952) (paper 4.3)"
    presets = PRESETS
    schema = schema_with(
        {
            "time.t_end": common("time.t_end", 0.3, "the paper: 0.3 s"),
            "time.dt": common("time.dt", "auto", "the paper: 1e-5 s"),
            "time.integrator": FLUID_INTEGRATOR,
            "output.every": common("output.every", 0.01),
        },
        {
            "preset": Param("modern", "Settings preset; every key below still overrides it.", choices=tuple(PRESETS)),
            "geometry.column_width": Param(0.114, "Width a of the water column.", low=0.0, low_open=True, unit="m"),
            "geometry.column_height": Param(0.114, "Height of the water column (the paper's second: 0.228).",
                                            low=0.0, low_open=True, unit="m"),
            "geometry.tank_length": Param(0.8, "Length of the tank floor.", low=0.0, low_open=True, unit="m"),
            "geometry.wall_height": Param(0.0, "Height of the side walls; 0 = 1.5 column heights.", low=0.0, unit="m"),
            "geometry.dx": Param(0.00326, "Particle spacing (the paper: 3.26 mm).", low=0.0, low_open=True, unit="m"),
            "geometry.count": Param("dimensions", 'Particles across the column: "dimensions" (round(a/dx), the stated size) '
                                    'or "paper" (round(a/dx) + 1, the paper\'s 36 x 36 and 36 x 71).',
                                    choices=("dimensions", "paper")),
            **{k: v for k, v in FLUID_SCHEMA.items()},
            "physics.B": Param(0.85e5, 'Tait constant B (the paper: 0.85e5 Pa); "auto": rho0 c0^2 / gamma.',
                               kind="float_or_auto", low=0.0, low_open=True, unit="Pa"),
            "physics.support_dx": Param("auto", 'Kernel support radius in units of dx; "auto": h = 1.3 dx for the '
                                        'kernels of support 2h or 3h (cubic spline 2.6 dx, quintic spline 3.9 dx), '
                                        '2.6 dx for Lucy\'s kernel (support h).', kind="float_or_auto", low=1.0, high=6.0),
            "physics.artificial_viscosity.alpha": Param(0.1, "Monaghan artificial viscosity alpha (paper eq. 8).", low=0.0),
        },
    )

    def check(self, params: dict[str, Any]) -> None:
        if params["geometry.tank_length"] < 2 * params["geometry.column_width"]:
            raise CaseError("geometry.tank_length must be at least twice geometry.column_width")
        if params["geometry.dx"] > params["geometry.column_width"] / 4:
            raise CaseError("geometry.dx must be at most a quarter of geometry.column_width")

    def build(self, params: dict[str, Any]) -> Case:
        dx = params["geometry.dx"]
        extra = 1 if params["geometry.count"] == "paper" else 0
        nx = int(round(params["geometry.column_width"] / dx)) + extra
        ny = int(round(params["geometry.column_height"] / dx)) + extra
        # "dimensions": cell centres (i + 1/2) dx, filling [0, a]; "paper": lattice nodes i dx
        offset = 0.0 if extra else 0.5
        width, height = nx * dx, ny * dx  # the extent the particles fill
        length = params["geometry.tank_length"]
        wall_height = params["geometry.wall_height"] or 1.5 * height
        g = params["physics.gravity"]
        model, kernel = fluid_model(params, dx=dx, height=height, gravity=g, h_over_dx=1.3)
        eos, h = model.eos, model.smoothing.h
        c = (np.arange(nx) + offset) * dx
        r = (np.arange(ny) + offset) * dx
        xx, yy = np.meshgrid(c, r)
        x_fluid = np.column_stack([xx.ravel(), yy.ravel()])
        surface = (ny - 1 + offset) * dx + 0.5 * dx  # top particle + dx/2
        p_f = tait_hydrostatic_pressure(np.clip(surface - x_fluid[:, 1], 0, None), rho0=eos.rho0, g=g, B=eos.b,
                                        gamma=eos.gamma)
        rho_f = tait_density(p_f, rho0=eos.rho0, B=eos.b, gamma=eos.gamma)
        particles = Particles.create(x_fluid, FLUID, rho=rho_f, p=p_f, m=rho_f * dx * dx, T=20.0)
        x_wall, wall_kind, planes = box_walls(params, length=length, wall_height=wall_height, dx=dx, top=False)
        if x_wall is not None:
            particles = particles.concat(Particles.create(x_wall, wall_kind, rho=eos.rho0, m=eos.rho0 * dx * dx,
                                                          T=20.0))
        margin = 4 * dx * params["boundary.layers"]
        lower = np.array([-margin, -margin])
        upper = np.array([length + margin, 3.0 * max(height, wall_height)])
        v_expected = 2.0 * math.sqrt(g * height)
        band = params["check.density_band"]
        scheme = WeaklyCompressible(kernel=kernel, model=model, domain=(lower, upper),
                                    search=params["neighbours.search"], planes=planes, v_expected=v_expected,
                                    density_band=(eos.rho0 * (1 - band), eos.rho0 * (1 + band)))
        info = {"dx": dx, "h": h, "h_over_dx": h / dx, "c0": eos.c0, "B": eos.b, "kernel": kernel.name,
                "column": [nx, ny], "column_width": width, "column_height": height, "n2": height / width,
                "v_expected": v_expected, "mach": v_expected / eos.c0}
        return Case(self.name, params, particles, scheme, (lower, upper), self, info)

    # -- probes ----------------------------------------------------------------------------------
    probe_every = 0.0025

    def probe(self, sim) -> dict[str, dict[str, float]]:
        """The surge front on the floor and the water height at the left wall (m)."""
        p = sim.particles
        dx = sim.case.info["dx"]
        fluid = p.kind == FLUID
        x = p.x[fluid]
        floor = x[:, 1] < 2.0 * dx
        wall = x[:, 0] < 2.0 * dx
        front = surge_front(x[floor, 0], dx)
        height = x[wall, 1].max() + 0.5 * dx if np.any(wall) else 0.0
        return {"front": {"t": sim.t, "x": float(front)}, "height": {"t": sim.t, "h": float(height)}}

    def live_plots(self, case: Case) -> list[LivePlot]:
        return live.live_plots(case)

    def live_curves(self, sim) -> list[LiveCurve]:
        return live.live_curves(sim)

    def finish(self, sim) -> dict[str, Any]:
        series = sim.probes.columns("front")
        front = np.column_stack([series["t"], series["x"]])
        height = sim.probes.columns("height")["h"]
        info = sim.case.info
        a, n2 = info["column_width"], info["n2"]
        n2_data = 1 if n2 < 1.5 else 2
        rmse, npts = martin_moyce.front_rmse(front[:, 0], front[:, 1], width=a, n2=n2_data)
        rmse25, npts25 = martin_moyce.front_rmse(front[:, 0], front[:, 1], width=a, n2=n2_data, T_max=2.5)

        def at(t):
            return float(np.interp(t, front[:, 0], front[:, 1])) if front[-1, 0] >= t - 1e-12 else None

        return {
            "front_at_0.1": at(0.1),
            "front_at_0.2": at(0.2),
            "front_final": float(front[-1, 1]),
            "front_rmse_vs_martin_moyce": rmse,
            "front_rmse_points": npts,
            "front_rmse_vs_martin_moyce_T2.5": rmse25,
            "residual_height_final": float(height[-1]),
            "martin_moyce_series": f"n2 = {n2_data}, a = 2.25 in, Froude-scaled to a = {a:.4g} m",
        }


CASE = DamBreakCase()
