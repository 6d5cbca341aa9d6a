"""The plate's live comparison (``sphlab lab``): the temperature along the centre line y = L/2
against x, with the Fourier series at the same time (transient; the steady series once the run
has reached steady state): ``reference_field``, the case's own
:meth:`~sphlab.cases.plate.case.PlateCase.reference_field`."""

from __future__ import annotations

import numpy as np

from ...particles import FLUID
from ..base import Case, LiveCurve, LivePlot


def centre_row(x: np.ndarray, size: float) -> np.ndarray:
    """The indices of the row of particles nearest y = size/2, sorted by x."""
    y = x[:, 1]
    row = np.flatnonzero(np.isclose(y, y[np.argmin(np.abs(y - 0.5 * size))]))
    return row[np.argsort(x[row, 0])]


def live_plots(case: Case, reference_field) -> list[LivePlot]:
    p, params = case.particles, case.params
    real = np.flatnonzero(p.kind == FLUID)
    x = p.x[real][centre_row(p.x[real], params["geometry.size"])]
    return [LivePlot("centre-line temperature", "x (m)", "T (°C) at y = L/2",
                     (x[:, 0], reference_field(params, x, 0.0, True)), "Fourier series, steady",
                     reference_style="line", legend="bottom_center")]


def live_curves(sim, reference_field) -> list[LiveCurve]:
    p, params = sim.particles, sim.case.params
    real = np.flatnonzero(p.kind == FLUID)
    row = real[centre_row(p.x[real], params["geometry.size"])]
    x = p.x[row]
    steady = bool(sim.scheme.finished)
    reference = reference_field(params, x, sim.t, steady) if sim.t > 0 else None
    return [LiveCurve(x[:, 0], p.T[row], x[:, 0] if reference is not None else None, reference)]
