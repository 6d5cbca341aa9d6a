"""Still water in an open tank: the paper's section 4.2 (hydrostatics).

``case.py``: parameters, set-up, probes and metrics; ``figures.py``: the figures of a run;
``acceptance.py``: the validation settings and limits.
"""

from .case import CASE

__all__ = ["CASE"]
