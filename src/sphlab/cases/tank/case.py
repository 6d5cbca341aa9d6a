"""Still water in an open tank: the paper's section 4.2 (hydrostatics).

A 1 m x 1 m tank of water at rest under gravity, on a square lattice of fluid particles, with
dummy wall particles below and beside it (and above it, with ``boundary.frame = "closed"``, the
paper's 636-particle frame). Particles must stay put and the pressure must follow the exact
hydrostatic pressure of the fluid as modelled. With ``geometry.dim = 3``, the same in a square
basin of ``geometry.width`` on each side (dummy walls below and on the four sides, open top);
the height is then the last axis, z.

* ``physics.pressure_form = "standard"``: real pressure, gravity in the momentum equation and the
  Tait EOS. The tank starts in hydrostatic equilibrium: the density of each particle is the
  hydrostatic one through the EOS and its mass is rho_i dx^dim.
* ``physics.pressure_form = "modified"``: the paper's modified pressure (eqs. 15-18): gravity is
  absorbed in the pressure, so a tank at rho0 feels no force at all.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..base import COMMON_SCHEMA, Case, CaseDefinition, LiveCurve, LivePlot, common, schema_with
from ...config import Param
from ...schemes.wcsph import WeaklyCompressible
from ...boundaries import basin_wall_layers
from ...config import CaseError
from ...particles import FLUID, VIRTUAL, Particles
from ...reference.hydrostatic import linear_hydrostatic_pressure, tait_density, tait_hydrostatic_pressure
from . import acceptance as validation
from . import live
from ..water import FLUID_INTEGRATOR, FLUID_SCHEMA, box_walls, fluid_model

METRIC_WINDOW = 0.5  # s: pressure errors are averaged over the last 0.5 s (the floor pressure rings)


class TankCase(CaseDefinition):
    name = "tank"
    acceptance = validation.CRITERIA
    reference_settings = validation.REFERENCE_SETTINGS
    quick_settings = validation.QUICK_SETTINGS
    description = "still water in a 1 m x 1 m open tank, pressure against hydrostatics (paper 4.2)"
    schema = schema_with(
        {
            "time.t_end": common("time.t_end", 5.0, "the paper: 5 s"),
            "time.dt": common("time.dt", "auto", "the paper: 1e-4 s"),
            "time.integrator": FLUID_INTEGRATOR,
            "output.every": common("output.every", 0.5),
            "physics.kernel": Param("auto", 'Smoothing kernel; "auto": the cubic spline in 2D, the quintic spline '
                                    'at h = dx in 3D (where water on the cubic spline does not stay at rest).',
                                    choices=("auto",) + COMMON_SCHEMA["physics.kernel"].choices),
        },
        {
            "geometry.width": Param(1.0, "Tank width (and water width).", low=0.0, low_open=True, unit="m"),
            "geometry.depth": Param(1.0, "Water depth H.", low=0.0, low_open=True, unit="m"),
            "geometry.np": Param(50, "Fluid particles along the depth (dx = depth / np).", low=4, high=2000),
            "geometry.dim": Param(2, "Dimensions: 2 (a tank of geometry.width), or 3 (a square basin of "
                                  "geometry.width on each side, open, with dummy walls).", choices=(2, 3)),
            "boundary.frame": Param("open", 'Wall particles: "open" top (default) or "closed" frame (the paper\'s 636).',
                                    choices=("open", "closed")),
            "physics.pressure_form": Param("standard", "Pressure form: standard Tait, or the paper's modified pressure.",
                                           choices=("standard", "modified")),
            **FLUID_SCHEMA,
        },
    )

    def build(self, params: dict[str, Any]) -> Case:
        width, depth, n = params["geometry.width"], params["geometry.depth"], params["geometry.np"]
        dim = params["geometry.dim"]
        dx = depth / n
        nx = int(round(width / dx))
        g = params["physics.gravity"]
        modified = params["physics.pressure_form"] == "modified"
        model, kernel = fluid_model(params, dx=dx, height=depth, gravity=0.0 if modified else g, dim=dim)
        eos, h = model.eos, model.smoothing.h
        rho0 = eos.rho0
        c = (np.arange(nx) + 0.5) * dx
        r = (np.arange(n) + 0.5) * dx
        if dim == 2:
            xx, yy = np.meshgrid(c, r)
            x_fluid = np.column_stack([xx.ravel(), yy.ravel()])
            x_wall, wall_kind, planes = box_walls(params, length=nx * dx, wall_height=depth, dx=dx,
                                                  top=params["boundary.frame"] == "closed")
        else:
            if params["boundary.type"] != "particles" or params["boundary.frame"] != "open":
                raise CaseError("geometry.dim = 3 takes boundary.type = \"particles\" and boundary.frame = "
                                "\"open\" (collision planes, Lennard-Jones walls and the closed frame are 2D)")
            xx, yy, zz = np.meshgrid(c, c, r, indexing="ij")
            x_fluid = np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])
            x_wall = basin_wall_layers(nx * dx, depth, dx, params["boundary.layers"])
            wall_kind, planes = VIRTUAL, np.zeros((0, 6))

        def state(y):
            """Initial pressure and density at height y: the hydrostatic equilibrium through the EOS
            (standard form), or rho0 and zero modified pressure (modified form)."""
            if modified:
                return np.zeros_like(y), np.full_like(y, rho0)
            p = tait_hydrostatic_pressure(np.clip(depth - y, 0.0, None), rho0=rho0, g=g, B=eos.b, gamma=eos.gamma)
            return p, tait_density(p, rho0=rho0, B=eos.b, gamma=eos.gamma)

        def mass(rho):
            """rho dx^dim, multiplied left to right (rho dx dx in 2D): a mass's last bit depends on the order."""
            m = rho
            for _ in range(dim):
                m = m * dx
            return m

        p_f, rho_f = state(x_fluid[:, -1])
        particles = Particles.create(x_fluid, FLUID, rho=rho_f, p=p_f, m=mass(rho_f), T=20.0)
        if x_wall is not None:
            p_w, rho_w = state(x_wall[:, -1])
            particles = particles.concat(Particles.create(x_wall, wall_kind, rho=rho_w, p=p_w, m=mass(rho_w), T=20.0))
        margin = 4 * dx * max(params["boundary.layers"], 1)
        lower = np.full(dim, -margin)
        upper = np.array([nx * dx + margin] * (dim - 1) + [depth + margin + (0.5 * depth)])
        scheme = WeaklyCompressible(
            kernel=kernel, model=model, domain=(lower, upper), search=params["neighbours.search"],
            planes=planes, v_expected=0.0,
            hydrostatic_offset=(rho0 * g, depth) if modified else None,
            density_band=(rho0 * (1 - params["check.density_band"]), rho0 * (1 + params["check.density_band"])),
        )
        info = {"dx": dx, "h": h, "h_over_dx": h / dx, "c0": eos.c0, "B": eos.b,
                "kernel": kernel.name, "support_radius": kernel.radius(h)}
        return Case(self.name, params, particles, scheme, (lower, upper), self, info)

    # -- probes and metrics --------------------------------------------------------------------
    probe_every = 0.01

    def exact_pressure(self, sim, y: np.ndarray) -> np.ndarray:
        """p_h(y): Tait-exact hydrostatics (standard form) or rho0 g (H - y) (modified form, rho = rho0)."""
        params, eos = sim.case.params, sim.scheme.model.eos
        depth = np.clip(params["geometry.depth"] - y, 0.0, None)
        if params["physics.pressure_form"] == "modified":
            return linear_hydrostatic_pressure(depth, rho0=eos.rho0, g=params["physics.gravity"])
        return tait_hydrostatic_pressure(depth, rho0=eos.rho0, g=params["physics.gravity"], B=eos.b, gamma=eos.gamma)

    def on_start(self, sim) -> None:
        p = sim.particles
        fluid = p.kind == FLUID
        y = p.x[fluid, -1]  # the height: the last axis
        # per-run values, kept by the run (never on this module's CASE, which every run shares)
        sim.case_state.update(x_initial=p.x[fluid].copy(), bottom=np.isclose(y, y.min()), top=np.isclose(y, y.max()))

    def probe(self, sim) -> dict[str, dict[str, float]]:
        """The pressure errors against the exact hydrostatic pressure, the kinetic energy and the
        largest speed of the water."""
        p, params = sim.particles, sim.case.params
        fluid = p.kind == FLUID
        x = p.x[fluid]
        pressure = sim.scheme.physical_pressure(p)[fluid]
        p_h = self.exact_pressure(sim, x[:, -1])
        scale = sim.scheme.params.rho0 * params["physics.gravity"] * params["geometry.depth"]
        bottom = sim.case_state["bottom"]
        speed2 = np.sum(p.v[fluid] ** 2, axis=1)
        return {"tank": {
            "t": sim.t,
            "pressure_l2_rel_error": float(np.sqrt(np.mean((pressure - p_h) ** 2)) / scale),
            "bottom_pressure_rel_error": float(abs(pressure[bottom].mean() - p_h[bottom].mean()) / p_h[bottom].mean()),
            "kinetic_energy": float(0.5 * np.sum(p.m[fluid] * speed2)),
            "max_speed": float(np.sqrt(speed2.max())),
        }}

    def live_plots(self, case: Case) -> list[LivePlot]:
        return live.live_plots(case)

    def live_curves(self, sim) -> list[LiveCurve]:
        return live.live_curves(sim)

    def finish(self, sim) -> dict[str, Any]:
        d = sim.probes.columns("tank")
        window = d["t"] >= sim.t - METRIC_WINDOW - 1e-12
        p = sim.particles
        fluid = p.kind == FLUID
        x = p.x[fluid]
        dx = sim.case.info["dx"]
        x_initial, top = sim.case_state["x_initial"], sim.case_state["top"]
        return {
            "pressure_l2_rel_error": float(d["pressure_l2_rel_error"][window].mean()),
            "bottom_pressure_rel_error": float(d["bottom_pressure_rel_error"][window].mean()),
            "max_displacement": float(np.max(np.linalg.norm(x - x_initial, axis=1))),
            "max_displacement_dx": float(np.max(np.linalg.norm(x - x_initial, axis=1)) / dx),
            "max_speed": float(np.sqrt(np.max(np.sum(p.v[fluid] ** 2, axis=1)))),
            "free_surface_drop": float(np.mean(x_initial[top, -1] - x[top, -1])),
            "metric_window_s": METRIC_WINDOW,
        }


CASE = TankCase()
