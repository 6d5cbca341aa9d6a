"""The built-in cases handed to the registry (:mod:`sphlab.registry`) with how their runs are
shown: each case folder's ``figures.py`` (its figures, picture settings and captions). Loaded
with the package, so that post-processing finds every built-in case's presentation by name."""

from __future__ import annotations

from . import registry
from .cases import CASES
from .cases.dambreak import figures as dambreak_figures
from .cases.dambreak3d import figures as dambreak3d_figures
from .cases.plate import figures as plate_figures
from .cases.tank import figures as tank_figures

for _name, _figures in (("plate", plate_figures), ("tank", tank_figures), ("dambreak", dambreak_figures),
                        ("dambreak3d", dambreak3d_figures)):
    registry.register(CASES[_name], _figures.PRESENTATION)
