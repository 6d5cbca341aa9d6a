"""Continuity equation and density diffusion."""

from __future__ import annotations

from .._jit import jit


@jit(inline=True)
def continuity_ab(m_b, v_ab_dot_grad_w):
    """Summand of the continuity equation, paper eq. (3): drho_a/dt = sum_b m_b v_ab . grad_w_ab."""
    return m_b * v_ab_dot_grad_w


@jit(inline=True)
def density_diffusion_ab(rho_a, rho_b, volume_b, r_dot_grad_w, inv_r2_eta2, hydrostatic_ab, delta, h, c0):
    """Density diffusion (delta-SPH) summand:

        D_a = delta h c0 sum_b 2 (rho_a - rho_b - rho^H_ab) (r_ab . grad_w_ab) / (r_ab^2 + 0.01 h^2) V_b

    With rho^H_ab = 0 this is Molteni & Colagrossi (2009, eq. 9); with the hydrostatic density
    difference rho^H_ab = rho0 (g . r_ab) / c0^2 (linearised) it is Fourtakas et al. (2019, eq. 13),
    which leaves a hydrostatic density field untouched (the Molteni-Colagrossi form diffuses the
    hydrostatic density gradient and biases the floor pressure). ``inv_r2_eta2`` = 1 / (r_ab^2 + 0.01 h^2).
    """
    return delta * h * c0 * 2.0 * (rho_a - rho_b - hydrostatic_ab) * r_dot_grad_w * inv_r2_eta2 * volume_b
