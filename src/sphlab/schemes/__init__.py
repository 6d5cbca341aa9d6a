"""Schemes: compositions of physical terms, as in the paper's flowcharts, behind one interface
(:class:`~sphlab.schemes.base.Scheme`).

* :class:`~sphlab.schemes.heat.HeatConduction`: static particles, the SPH Laplacian of the
  paper's eq. (12), Dirichlet walls held by virtual particles, explicit Euler.
* :class:`~sphlab.schemes.wcsph.WeaklyCompressible`: continuity, momentum, energy and the Tait
  EOS, with its compiled time loop.
"""

from .base import Scheme
from .wcsph import WeaklyCompressible
from .heat import HeatConduction

__all__ = ["HeatConduction", "Scheme", "WeaklyCompressible"]
