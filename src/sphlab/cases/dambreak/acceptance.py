"""Validation of the dam break (its defaults): the surge front Z = x/a follows Martin & Moyce's
(1952) measurements to an RMS difference below 0.15 for T <= 2.5."""

from ..base import Criterion, constant

REFERENCE_SETTINGS: dict = {}
QUICK_SETTINGS: dict = {}
CRITERIA = [
    Criterion("front_rmse_vs_martin_moyce_T2.5", constant(0.15), "0.15",
              "Martin & Moyce (1952) surge front Z(T), T ≤ 2.5"),
]
