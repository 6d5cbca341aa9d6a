"""Free-surface detection by the divergence of the position (Lee et al. 2008)."""

from __future__ import annotations

from .._jit import jit
from ..vectors import dot

THRESHOLD = {2: 1.5, 3: 2.4}
"""div r below which a particle is on the free surface, by dimension (Lee et al. 2008): div r
is the dimension in the bulk, about half of it on the surface."""


@jit(inline=True)
def div_r_ab(volume_b, r_ab, grad_w):
    """One pair of div r_a = sum_b V_b (x_b - x_a) . grad_w_ab = - sum_b V_b r_ab . grad_w_ab
    (Lee et al. 2008): 2 in the bulk in 2D (3 in 3D), about 1 (1.5) on a free surface."""
    return -(volume_b * dot(r_ab, grad_w))
