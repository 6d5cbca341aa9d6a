"""Validation of the tank (standard pressure form, 50 particles over the depth, 5 s): the pressure
follows rho0 g (H - y) and the water stays at rest."""

import math

from ..base import Criterion, constant

REFERENCE_SETTINGS = {"geometry.np": 50, "physics.pressure_form": "standard"}
QUICK_SETTINGS = {"time.t_end": 1.0}  # the pressure errors are averaged over the last 0.5 s


def dx(params: dict, summary: dict) -> float:
    """The particle spacing of a run (m)."""
    spacing = summary.get("info", {}).get("dx")
    return float(spacing) if spacing else params["geometry.depth"] / params["geometry.np"]


def standard_form(params: dict) -> bool:
    return params.get("physics.pressure_form", "standard") == "standard"


CRITERIA = [
    Criterion("pressure_l2_rel_error", constant(0.02), "0.02",
              "exact hydrostatic pressure; RMS error / (ρ0 g H)"),
    Criterion("bottom_pressure_rel_error", constant(0.015), "0.015",
              "exact hydrostatic pressure on the bottom row"),
    Criterion("max_displacement", lambda p, s: 0.5 * dx(p, s), "0.5 dx",
              "0: the water stays at rest", "m", applies=standard_form),
    Criterion("max_displacement", constant(1e-9), "1e-9 m",
              "0: the water stays at rest", "m", applies=lambda p: not standard_form(p)),
    Criterion("max_speed", lambda p, s: 1e-2 * math.sqrt(p["physics.gravity"] * p["geometry.depth"]),
              "1e-2 √(g H)", "0: the water stays at rest", "m/s"),
]
