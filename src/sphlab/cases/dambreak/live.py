"""The dam break's live comparison (``sphlab lab``): the surge front Z(T) and the residual height
H(tau) of the run so far over the points of Martin & Moyce (1952), Froude-scaled as in
:mod:`.figures` (Z = x/a, T = n t sqrt(g/a); H = eta/(n^2 a), tau = t sqrt(g/a))."""

from __future__ import annotations

import numpy as np

from ...reference import martin_moyce
from ..base import Case, LiveCurve, LivePlot


def _scales(params: dict, info: dict) -> tuple[float, float, int, float]:
    """a (column width, m), n^2 (height / width), the Martin & Moyce series to compare with, g."""
    a, n2 = info["column_width"], info["n2"]
    return a, n2, (1 if n2 < 1.5 else 2), params["physics.gravity"]


def live_plots(case: Case) -> list[LivePlot]:
    a, n2, n2_data, g = _scales(case.params, case.info)
    return [
        LivePlot("surge front", "T = n t √(g/a)", "Z = x / a", martin_moyce.surge_front(n2_data),
                 f"Martin & Moyce (1952), n² = {n2_data}", legend="bottom_right"),
        LivePlot("residual height at the left wall", "τ = t √(g/a)", "H = η / (n² a)",
                 martin_moyce.residual_height(n2_data), f"Martin & Moyce (1952), n² = {n2_data}",
                 legend="top_right"),
    ]


def live_curves(sim) -> list[LiveCurve]:
    """From the probe series recorded so far (``front``: t, x; ``height``: t, h)."""
    a, n2, _, g = _scales(sim.case.params, sim.case.info)
    front, height = sim.probes.columns("front"), sim.probes.columns("height")
    if not front:
        return [LiveCurve(np.empty(0), np.empty(0)), LiveCurve(np.empty(0), np.empty(0))]
    return [LiveCurve(martin_moyce.front_time(front["t"], width=a, n2=n2, g=g), front["x"] / a),
            LiveCurve(martin_moyce.height_time(height["t"], width=a, g=g), height["h"] / (n2 * a))]
