"""Validation of the plate: at 50 x 50 particles with layered virtual particles, the steady
temperature beyond one support radius from the sides stays within 0.5 °C of the converged
Fourier series (the contour arrangement errs by degrees there, see docs/plate.md)."""

from ..base import Criterion, constant

REFERENCE_SETTINGS = {"geometry.np": 50, "boundary.virtual": "layered"}
QUICK_SETTINGS: dict = {}
CRITERIA = [
    Criterion("max_abs_error_interior", constant(0.5), "0.5 °C",
              "Fourier series; beyond one support radius from the sides", "°C"),
]
