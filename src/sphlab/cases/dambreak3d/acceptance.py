"""Validation of the 3D dam break against MARIN's measurements (Kleefsman et al. 2005): the
sensors' NRMSE (10 ms means), the P1 peak, the wetting times and the water kept in the tank.

Two forms, each with its own limits, set from its measured values (docs/dambreak3d.md) with a
margin for another machine's last bits:

* the default run (dx = 5 cm, 6 s): ``sphlab validate dambreak3d``;
* the quick form (up to t = 0.6 s: the impact on P1 and the wetting of H3 and H2), which CI
  runs: ``sphlab validate dambreak3d --quick``.

At dx = 5 cm the column's height holds 11 particles: where the coarse run is far from the
measurement (the front's arrival, the impact on P1) its limits are wide and say so; the docs'
convergence table gives the finer resolutions."""

from ..base import Criterion, constant

REFERENCE_SETTINGS: dict = {}
QUICK_SETTINGS: dict = {"time.t_end": 0.6}
FULL_T = 6.0


def full(params: dict) -> bool:
    return params.get("time.t_end", FULL_T) >= FULL_T - 1e-9


def quick(params: dict) -> bool:
    return not full(params)


def within(metric: str, limit: float, reference: str, unit: str = "", applies=full) -> Criterion:
    text = f"{limit:g} s" if unit == "s" else f"{limit:g}"
    return Criterion(metric, constant(limit), text, reference, unit, applies=applies)


MEASURED = "Kleefsman et al. (2005)"
CRITERIA = [
    # the default run, dx = 5 cm, 6 s (set from its values with the quintic spline, the first row of
    # docs/dambreak3d.md's second table; the Wendland kernel's, the first table's, are within them)
    within("nrmse_H1", 0.14, f"{MEASURED}, H1"),
    within("nrmse_H2", 0.13, f"{MEASURED}, H2"),
    within("nrmse_H3", 0.18, f"{MEASURED}, H3"),
    within("nrmse_H4", 0.11, f"{MEASURED}, H4"),
    within("nrmse_P1", 0.20, f"{MEASURED}, P1"),
    within("nrmse_P3", 0.30, f"{MEASURED}, P3"),
    within("p1_peak_rel_error", 2.0, "P1 peak 10.2 kPa (measured, 10 ms mean)"),
    within("p1_peak_t_error", 0.08, "P1 peak at 0.418 s (measured, 10 ms mean)", "s"),
    within("wet_t_H3_error", 0.08, "H3 wet at 0.194 s (measured)", "s"),
    within("wet_t_H2_error", 0.06, "H2 wet at 0.358 s (measured)", "s"),
    within("mass_lost", 1e-3, "0: no water leaves the tank"),
    # the quick form, up to 0.6 s
    within("wet_t_H3_error", 0.08, "H3 wet at 0.194 s (measured)", "s", quick),
    within("wet_t_H2_error", 0.06, "H2 wet at 0.358 s (measured)", "s", quick),
    within("p1_peak_t_error", 0.08, "P1 peak at 0.418 s (measured, 10 ms mean)", "s", quick),
    within("nrmse_H2", 0.15, f"{MEASURED}, H2 up to 0.6 s", "", quick),
    within("nrmse_H4", 0.08, f"{MEASURED}, H4 up to 0.6 s", "", quick),
    within("mass_lost", 1e-12, "0: no water leaves the tank", "", quick),
]
