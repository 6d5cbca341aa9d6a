"""SPHERIC Test 2: a 3D dam break against a box (Kleefsman et al. 2005), checked sensor by
sensor against the water heights H1-H4 and the pressures P1-P8 measured at MARIN.

An open tank 3.22 x 1 x 1 m (x along it, z up); a column of water 1.228 x 1 x 0.55 m against the
wall at x = 3.22, at rest at t = 0 (the experiment's door, pulled up "almost instantaneously",
is not modelled, as in every numerical set-up of the test); a box 0.161 x 0.403 x 0.161 m on
the floor at x = 0.6635-0.8245, y = 0.295-0.698, its front face (x = 0.8245) towards the water.
Adami dummy walls (three layers) around the tank and a solid box of dummy particles; the modern
preset of the 2D dam break: the predictor-corrector, density diffusion (Fourtakas et al.
2019), laminar viscosity, but alpha = 0.02 (the 2D preset's 0.1 is, at h = dx and c0 = 33 m/s,
an artificial kinematic viscosity of about alpha h c0 / 10 = 0.016 m^2/s at dx = 0.05 m, which
slows the front: docs/dambreak3d.md); the Wendland C2 kernel at h = 1.3 dx (support 2.6 dx, the
kernel and h of PySPH's dam_break_3d: against the quintic spline at h = dx, sphlab's 3D kernel
elsewhere, a third fewer neighbours and steps 1.3 times longer; docs/dambreak3d.md compares the
two with the measurements); c0 = 10 sqrt(2 g H) (H = 0.55 m, the column).

Each axis of the tank, the column and the box is split into whole cells of a spacing within
half a cell of ``geometry.dx`` (3.22 m at dx = 0.04 m: 80 cells of 0.04025 m), so that every
solid face lies half a spacing from its particles; a particle's mass is rho times its cell's
volume.

Gauges (:mod:`.sensors`): H1-H4 on vertical lines at y = 0.5 and x = ``probes.heights_x``;
P1-P4 on the front face (z = 0.021, 0.061, 0.101, 0.141), P5-P8 on the top (x = 0.8035, 0.7635,
0.7235, 0.6835), all on the box's centre line in y (SPHERIC Fig. 7 puts them about 0.03 m to
either side of it: less than a particle spacing at the default dx = 5 cm, about one at 3 cm).
Every 1 ms of simulated time into ``probes/heights.csv`` and ``probes/pressures.csv``, each row
read at the first step that reaches its millisecond (its ``t``, less than one step after it): a
step cut to land on every millisecond would add a step in most of them (the CFL step is a
fraction of a millisecond), and a reading a fraction of a step late moves a 10 ms mean by less
than the step itself.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from ..base import COMMON_SCHEMA, Case, CaseDefinition, LiveCurve, LivePlot, common, schema_with
from ...boundaries import open_box_wall_layers
from ...config import CaseError, Param
from ...particles import FLUID, VIRTUAL, Particles
from ...reference import spheric2
from ...reference.hydrostatic import tait_density, tait_hydrostatic_pressure
from ...schemes.wcsph import WeaklyCompressible
from ..water import FLUID_INTEGRATOR, FLUID_SCHEMA, fluid_model
from . import acceptance as validation
from . import live
from .sensors import DRY_FRACTION, face_pressures, line_heights

FRONT_SENSOR_Z = (0.021, 0.061, 0.101, 0.141)  # m above the floor, P1-P4 (SPHERIC Fig. 7)
TOP_SENSOR_DX = (0.021, 0.061, 0.101, 0.141)  # m behind the front face, P5-P8


def cells_of(length: float, dx: float) -> tuple[int, float]:
    """(number of whole cells, their spacing) that fill ``length`` at a spacing close to dx."""
    n = max(1, int(round(length / dx)))
    return n, length / n


def block_lattice(origin, size, dx: float) -> tuple[np.ndarray, float]:
    """Cell centres filling the block ``origin`` + [0, size] (3D), and a cell's volume."""
    axes, volume = [], 1.0
    for o, s in zip(origin, size):
        n, spacing = cells_of(s, dx)
        axes.append(o + (np.arange(n) + 0.5) * spacing)
        volume *= spacing
    grid = np.meshgrid(*axes, indexing="ij")
    return np.column_stack([g.ravel() for g in grid]), volume


def parse_positions(text: str, key: str) -> list[float]:
    try:
        values = [float(v) for v in str(text).split(",")]
    except ValueError:
        values = []
    if len(values) != 4:
        raise CaseError(f'{key} = "{text}": expected four comma-separated x positions (m), e.g. '
                        f'"0.496,0.992,1.488,2.638"')
    return values


AUTO_KERNEL = "wendland_c2"
AUTO_SUPPORT_DX = 2.6
"""``physics.kernel = "auto"``: the Wendland C2 kernel (Wendland 1995) at h = 1.3 dx, as PySPH's
dam_break_3d runs it (``hdx = 1.3``, its Wendland kernel). Against the quintic spline at h = dx
(the 3D kernel of the other cases): fewer neighbours (a support of 2.6 dx, not 3 dx) and longer
steps (the CFL step grows with h); docs/dambreak3d.md ("The kernel") compares the two with the
measurements."""


def with_auto_kernel(params: dict[str, Any]) -> dict[str, Any]:
    """``params`` with ``physics.kernel = "auto"`` made :data:`AUTO_KERNEL`, and its support
    :data:`AUTO_SUPPORT_DX` where ``physics.support_dx`` is "auto" too."""
    if params["physics.kernel"] != "auto":
        return params
    support = AUTO_SUPPORT_DX if params["physics.support_dx"] == "auto" else params["physics.support_dx"]
    return {**params, "physics.kernel": AUTO_KERNEL, "physics.support_dx": support}


class DamBreak3DCase(CaseDefinition):
    name = "dambreak3d"
    acceptance = validation.CRITERIA
    reference_settings = validation.REFERENCE_SETTINGS
    quick_settings = validation.QUICK_SETTINGS
    description = "SPHERIC Test 2: a 3D dam break against a box, sensor by sensor against MARIN's data"
    schema = schema_with(
        {
            "time.t_end": common("time.t_end", 6.0, "SPHERIC: 6 s"),
            "time.integrator": FLUID_INTEGRATOR,
            "output.every": common("output.every", 0.2),
            "physics.kernel": Param("auto", 'Smoothing kernel; "auto": the Wendland C2 kernel at h = 1.3 dx.',
                                    choices=("auto",) + COMMON_SCHEMA["physics.kernel"].choices),
        },
        {
            "geometry.dx": Param(0.05, "Particle spacing (the validation resolution: 0.02).", low=0.0,
                                 low_open=True, unit="m"),
            "geometry.tank_length": Param(3.22, "Tank length (x).", low=0.0, low_open=True, unit="m"),
            "geometry.tank_width": Param(1.0, "Tank width (y).", low=0.0, low_open=True, unit="m"),
            "geometry.tank_height": Param(1.0, "Tank wall height (z).", low=0.0, low_open=True, unit="m"),
            "geometry.column_length": Param(1.228, "Length of the water column, against the far wall.", low=0.0,
                                            low_open=True, unit="m"),
            "geometry.column_height": Param(0.55, "Height H of the water column.", low=0.0, low_open=True, unit="m"),
            "geometry.box_x": Param(0.6635, "The box's back face, from the near wall (x).", low=0.0, unit="m"),
            "geometry.box_y": Param(0.295, "The box's side, from the wall y = 0.", low=0.0, unit="m"),
            "geometry.box_length": Param(0.161, "Box length (x).", low=0.0, low_open=True, unit="m"),
            "geometry.box_width": Param(0.403, "Box width (y).", low=0.0, low_open=True, unit="m"),
            "geometry.box_height": Param(0.161, "Box height (z).", low=0.0, low_open=True, unit="m"),
            "probes.heights_x": Param("0.496,0.992,1.488,2.638", "x of the height gauges H1-H4 (m), at y = half "
                                      "the tank width.", kind="str"),
            **FLUID_SCHEMA,
            "physics.support_dx": Param("auto", 'Kernel support radius in units of dx; "auto": 2.6 dx for the '
                                        'Wendland C2 kernel of physics.kernel = "auto" (h = 1.3 dx), else the 3D '
                                        'support of the other cases (the quintic spline 3 dx, h = dx; 2 dx for the '
                                        'others).', kind="float_or_auto", low=1.0, high=6.0),
            "physics.c0": Param("auto", 'Reference speed of sound; "auto": 10 sqrt(2 g H).', kind="float_or_auto",
                                low=0.0, low_open=True, unit="m/s"),
            "physics.artificial_viscosity.alpha": Param(0.02, "Monaghan artificial viscosity alpha (paper eq. 8).",
                                                        low=0.0),
            # the splash over the box throws thin sheets of water whose density falls as they
            # stretch: a state of the flow, not a divergence, as in the 2D dam break's paper preset
            "check.density_band": replace(FLUID_SCHEMA["check.density_band"], default=0.6),
        },
    )

    def check(self, params: dict[str, Any]) -> None:
        length, width, height = (params[f"geometry.tank_{k}"] for k in ("length", "width", "height"))
        box_x0, box_y0 = params["geometry.box_x"], params["geometry.box_y"]
        box_x1, box_y1 = box_x0 + params["geometry.box_length"], box_y0 + params["geometry.box_width"]
        if box_x1 >= length or box_y1 > width or params["geometry.box_height"] >= height:
            raise CaseError(f"the box (geometry.box_x, box_y, box_length, box_width, box_height) must lie inside "
                            f"the tank [0, {length:g}] x [0, {width:g}] x [0, {height:g}) m")
        if length - params["geometry.column_length"] <= box_x1:
            raise CaseError(f"the column (geometry.column_length = {params['geometry.column_length']:g} m from "
                            f"x = {length:g}) overlaps the box, whose front face is at x = {box_x1:g} m")
        if params["geometry.column_height"] >= height:
            raise CaseError("geometry.column_height must be below geometry.tank_height")
        if params["boundary.type"] != "particles":
            raise CaseError('dambreak3d takes boundary.type = "particles" (collision planes and Lennard-Jones '
                            'walls are 2D)')
        if params["geometry.box_height"] <= FRONT_SENSOR_Z[-1] or params["geometry.box_length"] <= TOP_SENSOR_DX[-1]:
            raise CaseError(f"geometry.box_height and geometry.box_length must pass {FRONT_SENSOR_Z[-1]} m: the "
                            f"pressure sensors P4 and P8 lie there on the box's faces")
        for x in parse_positions(params["probes.heights_x"], "probes.heights_x"):
            if not 0.0 < x < length:
                raise CaseError(f"probes.heights_x: {x:g} m lies outside the tank (0, {length:g}) m")
            if box_x0 <= x <= box_x1 and box_y0 <= 0.5 * width <= box_y1:
                raise CaseError(f"probes.heights_x: {x:g} m lies inside the box (x {box_x0:g}-{box_x1:g} m)")
        if params["geometry.dx"] > params["geometry.box_length"] / 2:
            raise CaseError("geometry.dx must be at most half of geometry.box_length (two particles across the box)")

    def build(self, params: dict[str, Any]) -> Case:
        dx = params["geometry.dx"]
        length, width, height = (params[f"geometry.tank_{k}"] for k in ("length", "width", "height"))
        column_length, column_height = params["geometry.column_length"], params["geometry.column_height"]
        g = params["physics.gravity"]
        # c0 = 10 sqrt(2 g H): fluid_model takes 10 sqrt(g height)
        model, kernel = fluid_model(with_auto_kernel(params), dx=dx, height=2.0 * column_height, gravity=g, dim=3)
        eos, h = model.eos, model.smoothing.h
        layers = params["boundary.layers"]

        x_fluid, cell_volume = block_lattice((length - column_length, 0.0, 0.0), (column_length, width, column_height),
                                             dx)
        p_f = tait_hydrostatic_pressure(np.clip(column_height - x_fluid[:, 2], 0, None), rho0=eos.rho0, g=g, B=eos.b,
                                        gamma=eos.gamma)
        rho_f = tait_density(p_f, rho0=eos.rho0, B=eos.b, gamma=eos.gamma)
        particles = Particles.create(x_fluid, FLUID, rho=rho_f, p=p_f, m=rho_f * cell_volume, T=20.0)

        cells, spacing = zip(*(cells_of(s, dx) for s in (length, width, height)))
        x_tank = open_box_wall_layers(cells, spacing, layers)
        box_origin = (params["geometry.box_x"], params["geometry.box_y"], 0.0)
        box_size = (params["geometry.box_length"], params["geometry.box_width"], params["geometry.box_height"])
        x_box, box_volume = block_lattice(box_origin, box_size, dx)
        tank_volume = float(np.prod(spacing))
        particles = particles.concat(Particles.create(x_tank, VIRTUAL, rho=eos.rho0, m=eos.rho0 * tank_volume,
                                                      T=20.0))
        particles = particles.concat(Particles.create(x_box, VIRTUAL, rho=eos.rho0, m=eos.rho0 * box_volume,
                                                      T=20.0))
        margin = 4 * dx * layers
        # the open top: water thrown above the walls is still in the domain; below the floor it is not
        lower = np.array([-margin, -margin, -margin])
        upper = np.array([length + margin, width + margin, 3.0 * height])
        v_expected = math.sqrt(2.0 * g * column_height)
        band = params["check.density_band"]
        scheme = WeaklyCompressible(kernel=kernel, model=model, domain=(lower, upper),
                                    search=params["neighbours.search"], planes=np.zeros((0, 6)),
                                    v_expected=v_expected,
                                    density_band=(eos.rho0 * (1 - band), eos.rho0 * (1 + band)))
        box_x1 = box_origin[0] + box_size[0]
        y_mid = box_origin[1] + 0.5 * box_size[1]
        gauges = [[x, 0.5 * width] for x in parse_positions(params["probes.heights_x"], "probes.heights_x")]
        sensors = ([[box_x1, y_mid, z] for z in FRONT_SENSOR_Z]
                   + [[box_x1 - d, y_mid, box_size[2]] for d in TOP_SENSOR_DX])
        info = {"dx": dx, "h": h, "h_over_dx": h / dx, "c0": eos.c0, "B": eos.b, "kernel": kernel.name,
                "support_radius": kernel.radius(h), "v_expected": v_expected, "mach": v_expected / eos.c0,
                "gauges": gauges, "sensors": sensors,
                "water_volume": float(len(x_fluid) * cell_volume)}
        return Case(self.name, params, particles, scheme, (lower, upper), self, info)

    # -- probes ----------------------------------------------------------------------------------
    probe_every = 0.001
    probes_land = False  # each row at the first step that reaches its millisecond (the module's docstring)

    def probe(self, sim) -> dict[str, dict[str, float]]:
        """The water heights H1-H4 (m) and the pressures P1-P8 (Pa) (:mod:`.sensors`)."""
        p = sim.particles
        info = sim.case.info
        fluid = p.kind == FLUID
        x = np.ascontiguousarray(p.x[fluid])
        volume = p.m[fluid] / p.rho[fluid]
        scheme = sim.scheme
        radius = info["support_radius"]
        code = scheme.kernel.code
        heights = line_heights(x, volume, np.asarray(info["gauges"], float), info["h"], radius, code)
        pressure = face_pressures(x, np.ascontiguousarray(scheme.physical_pressure(p)[fluid]), p.rho[fluid], volume,
                                  np.asarray(info["sensors"], float), -sim.case.params["physics.gravity"], info["h"],
                                  radius, code, DRY_FRACTION)
        return {"heights": {"t": sim.t, **{name: float(v) for name, v in zip(spheric2.HEIGHTS, heights)}},
                "pressures": {"t": sim.t, **{name: float(v) for name, v in zip(spheric2.PRESSURES, pressure)}}}

    def on_start(self, sim) -> None:
        p = sim.particles
        sim.case_state["water_mass"] = float(p.m[p.kind == FLUID].sum())

    def live_plots(self, case: Case) -> list[LivePlot]:
        return live.live_plots(case)

    def live_curves(self, sim) -> list[LiveCurve]:
        return live.live_curves(sim)

    def finish(self, sim) -> dict[str, Any]:
        t_max = min(spheric2.T_COMPARE, sim.t)
        heights = sim.probes.columns("heights")
        pressures = sim.probes.columns("pressures")
        metrics: dict[str, Any] = {}
        for name in spheric2.HEIGHTS:
            metrics[f"nrmse_{name}"] = spheric2.nrmse(name, heights["t"], heights[name], t_max)
        for name in spheric2.PRESSURES:
            metrics[f"nrmse_{name}"] = spheric2.nrmse(name, pressures["t"], pressures[name], t_max)
        peak, when = spheric2.peak(pressures["t"], pressures["P1"], t_max=min(t_max, 1.0))
        metrics["p1_peak_Pa"], metrics["p1_peak_t"] = peak, when
        for name in ("H1", "H2", "H3"):
            metrics[f"wet_t_{name}"] = spheric2.wet_time(heights["t"], heights[name])
        p = sim.particles
        params = sim.case.params
        x = p.x[p.kind == FLUID]
        # in the tank: inside its walls' outer faces (a particle pressed a little into a wall layer
        # at an impact is still in the tank; water thrown over the walls is not)
        wall = params["boundary.layers"] * params["geometry.dx"]
        inside = ((x[:, 0] >= -wall) & (x[:, 0] <= params["geometry.tank_length"] + wall) & (x[:, 1] >= -wall)
                  & (x[:, 1] <= params["geometry.tank_width"] + wall) & (x[:, 2] >= -wall))
        start = sim.case_state.get("water_mass") or float(p.m[p.kind == FLUID].sum())
        metrics["mass_change"] = float(p.m[p.kind == FLUID][inside].sum()) / start - 1.0
        metrics["mass_lost"] = 0.0 - metrics["mass_change"]  # what a limit checks: the water that left the tank
        measured = spheric2.measured_summary(t_max)
        for key, value in measured.items():
            metrics[f"measured_{key}"] = value
        metrics["p1_peak_rel_error"] = abs(peak / measured["p1_peak_Pa"] - 1.0)
        metrics["p1_peak_t_error"] = abs(when - measured["p1_peak_t"])
        for name in ("H1", "H2", "H3"):
            wet, wet_measured = metrics[f"wet_t_{name}"], measured[f"wet_t_{name}"]
            # a gauge the water has not reached (yet) has no error: None, which fails a limit
            metrics[f"wet_t_{name}_error"] = None if wet is None else abs(wet - wet_measured)
        metrics["compared_up_to_s"] = t_max
        return metrics


CASE = DamBreak3DCase()
