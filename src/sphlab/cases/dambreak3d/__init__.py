"""SPHERIC Test 2: the 3D dam break against a box (Kleefsman et al. 2005).

``case.py``: parameters, set-up, probes and metrics; ``sensors.py``: how the gauges read the
particles; ``figures.py``: the figures of a run; ``acceptance.py``: the validation settings and
limits.
"""

from .case import CASE

__all__ = ["CASE"]
