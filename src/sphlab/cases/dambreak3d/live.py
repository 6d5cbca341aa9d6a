"""The 3D dam break's live comparison (``sphlab lab``): the water height H2 and the pressure P1 of
the run so far over MARIN's measured signals."""

from __future__ import annotations

import numpy as np

from ...reference import spheric2
from ..base import Case, LiveCurve, LivePlot

SHOWN = (("heights", "H2", "water height H2", "H2 (m)"), ("pressures", "P1", "pressure P1 (box front)", "P1 (Pa)"))


def live_plots(case: Case) -> list[LivePlot]:
    plots = []
    for _, sensor, title, label in SHOWN:
        t, y = spheric2.measured(sensor)
        keep = t <= case.t_end
        plots.append(LivePlot(title, "t (s)", label, (t[keep], y[keep]), "Kleefsman et al. (2005), measured",
                              reference_style="line", legend="top_right"))
    return plots


def live_curves(sim) -> list[LiveCurve]:
    curves = []
    for table, sensor, _, _ in SHOWN:
        series = sim.probes.columns(table)
        if not series:
            curves.append(LiveCurve(np.empty(0), np.empty(0)))
        else:
            curves.append(LiveCurve(np.asarray(series["t"]), np.asarray(series[sensor])))
    return curves
