"""sphlab: a Smoothed Particle Hydrodynamics laboratory.

>>> import sphlab
>>> case = sphlab.load_case("plate", overrides={"geometry.np": 30})
>>> result = sphlab.run(case, out="runs/plate30")
>>> result.summary["metrics"]["max_abs_error"]
"""

from . import catalogue  # noqa: F401  (the built-in cases' presentations, into the registry)
from ._version import __version__
from .cases import Case, load_case
from .kernels import KERNELS
from .particles import Particles
from .runner import resume, run
from .sweeps import sweep

__all__ = ["Case", "KERNELS", "Particles", "load_case", "resume", "run", "sweep", "__version__"]
