"""Weakly compressible SPH in two and three dimensions: continuity, momentum, energy and the
Tait equation of state, one concept a module:

* :mod:`.params`: the models in their compiled form, the optional terms, one call's span;
* :mod:`.state`: the arrays (the particles in cell order, the work arrays);
* :mod:`.sort`: the counting sort by cell, and the way back;
* :mod:`.pairs`: the walk over a block of cells, the pair lists and their skin;
* :mod:`.passes`: one rate evaluation (wall pressure, fluid sums, rates);
* :mod:`.stepper`: the stepping loop, calling the integrators' steps by name;
* :mod:`.scheme`: :class:`WeaklyCompressible`, the scheme as the simulation drives it.
"""

from .params import DENSITY_DIFFUSION, NEAR_WIDTH, NEIGHBOUR_SKIN, FluidParams, terms_of
from .scheme import WeaklyCompressible

__all__ = ["DENSITY_DIFFUSION", "NEAR_WIDTH", "NEIGHBOUR_SKIN", "FluidParams", "WeaklyCompressible", "terms_of"]
