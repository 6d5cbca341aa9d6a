"""Heat diffusion in a flat plate: the paper's section 4.1.

A square plate at a uniform initial temperature; each side held at its own temperature by virtual
particles; static real particles on a lattice (dx = size / np) conduct heat through the SPH
Laplacian of the paper's eq. (12). The run stops at steady state (max |dT/dt| below
``steady.tol``) or at ``time.t_end``, and is compared with the Fourier-series solution.

Virtual particle arrangements (``boundary.virtual``):

* ``"contour"``: the paper's: one row of virtual particles on the plate's contour, two per real
  particle spacing, each held at its side's temperature (corners at the mean of the two sides).
* ``"layered"``: lattice layers outside each side, deep enough to fill the kernel support, each
  holding the mirrored temperature 2 T_wall - T_image of its mirror image inside the plate, which
  keeps the wall temperature on the wall line (corner ghosts mirror through both sides).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import acceptance as validation
from . import live
from ..base import Case, CaseDefinition, LiveCurve, LivePlot, common, schema_with
from ...config import CaseError, Param
from ...kernels import get_kernel
from ...particles import FLUID, VIRTUAL, Particles
from ...reference.heat import plate_steady, plate_transient
from ...schemes.heat import HeatConduction

SIDES = ("top", "bottom", "left", "right")


def lattice(np_side: int, size: float) -> np.ndarray:
    """Real particle positions: cell centres of an np x np lattice, row-major (x fastest)."""
    dx = size / np_side
    c = (np.arange(np_side) + 0.5) * dx
    xx, yy = np.meshgrid(c, c)
    return np.column_stack([xx.ravel(), yy.ravel()])


def contour_virtual(np_side: int, size: float, T_side: dict[str, float]):
    """The paper's virtual particles: on the contour, spacing dx/2, fixed side temperatures."""
    n = 2 * np_side
    s = np.arange(n) * size / n
    pts, temps = [], []
    for k in range(n):  # walk the contour: bottom, right, top, left (each side's first point is a corner)
        pts.append((s[k], 0.0)); temps.append(T_side["bottom"] if k else 0.5 * (T_side["bottom"] + T_side["left"]))
        pts.append((size, s[k])); temps.append(T_side["right"] if k else 0.5 * (T_side["right"] + T_side["bottom"]))
        pts.append((size - s[k], size)); temps.append(T_side["top"] if k else 0.5 * (T_side["top"] + T_side["right"]))
        pts.append((0.0, size - s[k])); temps.append(T_side["left"] if k else 0.5 * (T_side["left"] + T_side["top"]))
    x = np.array(pts)
    offset = np.array(temps)
    return x, offset, np.zeros(len(x)), np.zeros(len(x), dtype=np.int64)


def layered_virtual(np_side: int, size: float, layers: int, T_side: dict[str, float]):
    """Mirrored ghost layers: ghost (i, j) outside the plate images the real particle mirrored
    through the side(s) it lies beyond; T_g = 2 T_wall - T_image (one side), T_g = T_image
    (a corner, mirrored through two sides: the mean of the two orders of reflection)."""
    dx = size / np_side
    pts, offset, scale, image = [], [], [], []
    for j in range(-layers, np_side + layers):
        for i in range(-layers, np_side + layers):
            inside_x = 0 <= i < np_side
            inside_y = 0 <= j < np_side
            if inside_x and inside_y:
                continue
            ii = i if inside_x else (-1 - i if i < 0 else 2 * np_side - 1 - i)
            jj = j if inside_y else (-1 - j if j < 0 else 2 * np_side - 1 - j)
            pts.append(((i + 0.5) * dx, (j + 0.5) * dx))
            image.append(jj * np_side + ii)
            if inside_x != inside_y:
                wall = T_side["left" if i < 0 else "right"] if not inside_x else T_side["bottom" if j < 0 else "top"]
                offset.append(2.0 * wall); scale.append(-1.0)
            else:
                offset.append(0.0); scale.append(1.0)
    return np.array(pts), np.array(offset), np.array(scale), np.array(image, dtype=np.int64)


class PlateCase(CaseDefinition):
    name = "plate"
    acceptance = validation.CRITERIA
    reference_settings = validation.REFERENCE_SETTINGS
    quick_settings = validation.QUICK_SETTINGS
    description = "heat diffusion in a 1 m x 1 m plate, hot top side, against the Fourier series (paper 4.1)"
    schema = schema_with(
        {
            "time.t_end": Param(2.0, "Simulated time limit (the run stops earlier at steady state).",
                                low=0.0, low_open=True, unit="s"),
            "time.dt": Param("auto", 'Time step: "auto", the explicit-Euler stability limit (the steady state '
                             'does not depend on the step); the paper used 1e-5 s.',
                             kind="float_or_auto", low=0.0, low_open=True, unit="s"),
            "time.integrator": Param("euler", "Time integrator (heat conduction: explicit Euler).",
                                     choices=("euler",)),
            "output.every": common("output.every", 0.05),
        },
        {
            "geometry.np": Param(50, "Real particles per side (the paper: 50 to 90).", low=4, high=2000),
            "geometry.size": Param(1.0, "Side of the square plate.", low=0.0, low_open=True, unit="m"),
            "boundary.virtual": Param("layered", "Virtual particle arrangement.", choices=("layered", "contour")),
            "boundary.T_top": Param(100.0, "Temperature of the top side.", unit="deg C"),
            "boundary.T_bottom": Param(0.0, "Temperature of the bottom side.", unit="deg C"),
            "boundary.T_left": Param(0.0, "Temperature of the left side.", unit="deg C"),
            "boundary.T_right": Param(0.0, "Temperature of the right side.", unit="deg C"),
            "initial.T": Param(0.0, "Initial temperature of the plate.", unit="deg C"),
            "physics.diffusivity": Param(1.0, "Thermal diffusivity alpha.", low=0.0, low_open=True, unit="m^2/s"),
            "physics.support_dx": Param(2.5, "Kernel support radius (influence radius kh) in units of dx.",
                                        low=0.5, high=10.0),
            "steady.tol": Param(0.1, "Steady state when max |dT/dt| falls below this; 0 = run to t_end.",
                                low=0.0, unit="deg C/s"),
            "reference.n_terms": Param("auto", 'Terms of the steady Fourier series: "auto": summed to convergence '
                                       '(tail below 1e-40 of the side temperature); an integer N: the series '
                                       'truncated at N terms (the paper: 90, which leaves 3.7 deg C of its own '
                                       'error at the particle next to the hot corner at np = 90).',
                                       kind="float_or_auto", low=1, high=100000),
        },
    )

    def check(self, params: dict[str, Any]) -> None:
        n_terms = params["reference.n_terms"]
        if n_terms != "auto" and n_terms != int(n_terms):
            raise CaseError(f"reference.n_terms = {n_terms!r} is not accepted; expected \"auto\" or an integer")

    def build(self, params: dict[str, Any]) -> Case:
        n = params["geometry.np"]
        size = params["geometry.size"]
        dx = size / n
        kernel = get_kernel(params["physics.kernel"])
        radius = params["physics.support_dx"] * dx
        h = radius / kernel.support
        T_side = {s: params[f"boundary.T_{s}"] for s in SIDES}
        x_real = lattice(n, size)
        if params["boundary.virtual"] == "contour":
            x_virt, offset, scale, image = contour_virtual(n, size, T_side)
        else:
            layers = int(math.ceil(params["physics.support_dx"] - 1e-9))
            x_virt, offset, scale, image = layered_virtual(n, size, layers, T_side)
        rho, volume = 1.0, dx * dx  # static particles: only the volume m/rho enters eq. (12)
        real = Particles.create(x_real, FLUID, rho=rho, m=rho * volume, T=params["initial.T"])
        virt = Particles.create(x_virt, VIRTUAL, rho=rho, m=rho * volume, T=0.0)
        particles = real.concat(virt)
        ghost = np.arange(len(x_real), particles.n, dtype=np.int64)
        scheme = HeatConduction(kernel=kernel, h=h, diffusivity=params["physics.diffusivity"],
                                ghost=ghost, ghost_image=image, ghost_offset=offset, ghost_scale=scale,
                                search=params["neighbours.search"], steady_tol=params["steady.tol"])
        # initial ghost temperatures follow the initial field
        particles.T[ghost] = offset + scale * particles.T[image]
        margin = radius + dx
        domain = (np.array([-margin, -margin]), np.array([size + margin, size + margin]))
        info = {"dx": dx, "h": h, "support_radius": radius, "kernel": kernel.name}
        return Case(self.name, params, particles, scheme, domain, self, info)

    # -- results ---------------------------------------------------------------------------------
    @staticmethod
    def reference_field(params: dict[str, Any], x: np.ndarray, t: float, steady: bool) -> np.ndarray:
        """The Fourier-series solution at the points x (steady, or at time t): converged unless
        ``reference.n_terms`` asks for the truncated series (the paper's 90 terms)."""
        n_terms = params.get("reference.n_terms", "auto")
        kw = dict(size=params["geometry.size"], n_terms=None if n_terms == "auto" else int(n_terms),
                  **{f"T_{s}": params[f"boundary.T_{s}"] for s in SIDES})
        if steady:
            return plate_steady(x[:, 0], x[:, 1], **kw)
        return plate_transient(x[:, 0], x[:, 1], t, diffusivity=params["physics.diffusivity"],
                               T_initial=params["initial.T"], **kw)

    def live_plots(self, case: Case) -> list[LivePlot]:
        return live.live_plots(case, self.reference_field)

    def live_curves(self, sim) -> list[LiveCurve]:
        return live.live_curves(sim, self.reference_field)

    def finish(self, sim) -> dict[str, Any]:
        p, params = sim.particles, sim.case.params
        real = p.kind == FLUID
        x, T = p.x[real], p.T[real]
        steady = sim.scheme.finished
        T_ref = self.reference_field(params, x, sim.t, steady)
        err = np.abs(T - T_ref)
        size = params["geometry.size"]
        wall_distance = np.minimum.reduce([x[:, 0], size - x[:, 0], x[:, 1], size - x[:, 1]])
        interior = wall_distance > sim.case.info["support_radius"]
        k = int(np.argmax(err))
        T_max_side = max(abs(params[f"boundary.T_{s}"]) for s in SIDES) or 1.0
        return {
            "max_abs_error": float(err.max()),
            "max_rel_error": float(err.max() / T_max_side),
            "max_abs_error_interior": float(err[interior].max()) if np.any(interior) else None,
            "where_max_error": [float(x[k, 0]), float(x[k, 1])],
            "t_steady": sim.scheme.t_steady,
            "reference": "steady Fourier series" if steady else "transient Fourier series",
            "reference_terms": ("converged" if params["reference.n_terms"] == "auto"
                                else f"{int(params['reference.n_terms'])} terms"),
            "max_rate_final": sim.scheme.max_rate,
            "mean_neighbours": sim.scheme.mean_neighbours(),
        }


CASE = PlateCase()
