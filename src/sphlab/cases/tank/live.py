"""The tank's live comparison (``sphlab lab``): the pressure of every fluid particle against its
depth, over the hydrostatic line p = rho0 g (H - y) (and, in the standard form, the exact
pressure of the Tait fluid, :func:`~sphlab.reference.hydrostatic.tait_hydrostatic_pressure`)."""

from __future__ import annotations

import numpy as np

from ...particles import FLUID
from ...reference.hydrostatic import linear_hydrostatic_pressure
from ..base import Case, LiveCurve, LivePlot

MAX_POINTS = 4000  # particles drawn at most (every k-th beyond): what a plot of this size shows


def live_plots(case: Case) -> list[LivePlot]:
    params = case.params
    depth = params["geometry.depth"]
    d = np.linspace(0.0, depth, 50)
    p_h = linear_hydrostatic_pressure(d, rho0=params["physics.rho0"], g=params["physics.gravity"])
    return [LivePlot("pressure against depth", "p (Pa)", "depth H - y (m)", (p_h, d), "ρ0 g (H - y)",
                     reference_style="line", run_style="points", invert_y=True,
                     legend="bottom_left")]


def live_curves(sim) -> list[LiveCurve]:
    p = sim.particles
    fluid = np.flatnonzero(p.kind == FLUID)
    fluid = fluid[:: max(1, -(-fluid.size // MAX_POINTS))]  # every k-th: MAX_POINTS at most
    pressure = sim.scheme.physical_pressure(p)[fluid]
    depth = sim.case.params["geometry.depth"] - p.x[fluid, -1]
    return [LiveCurve(pressure, depth)]
