"""Free-surface detection by the divergence of the position (Lee et al. 2008)."""

from __future__ import annotations

from .._jit import jit


@jit(inline=True)
def div_r_ab(volume_b, rx, ry, gw0, gw1):
    """One pair of div r_a = sum_b V_b (x_b - x_a) . grad_w_ab = - sum_b V_b r_ab . grad_w_ab
    (Lee et al. 2008): 2 in the bulk in 2D, about 1 on a free surface."""
    return -(volume_b * (rx * gw0 + ry * gw1))
