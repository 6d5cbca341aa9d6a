"""Dam break: the collapse of a water column (paper section 4.3), against Martin & Moyce (1952).

``case.py``: parameters, set-up, probes and metrics; ``figures.py``: the figures of a run;
``acceptance.py``: the validation settings and limits.
"""

from .case import CASE

__all__ = ["CASE"]
