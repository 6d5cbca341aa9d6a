"""Energy equation and heat conduction.

The paper's eq. (12) is the SPH Laplacian of Brookshaw (1985), as used by Cleary & Monaghan (1999)
for heat conduction:

    dT_a/dt = alpha * sum_b (m_b / rho_b) * 2 (T_a - T_b) (r_ab . grad_w_ab) / (|r_ab|^2 + eta^2)

with r_ab = x_a - x_b, grad_w_ab the kernel gradient with respect to x_a (so r_ab . grad_w_ab <= 0)
and eta^2 = 0.01 h^2 to keep the denominator away from zero.
"""

from __future__ import annotations

from .._jit import jit

ETA2_FACTOR = 0.01  # eta^2 = 0.01 h^2 (Monaghan 1992)


@jit(inline=True)
def inv_r2_eta2(r2, h):
    """1 / (r_ab^2 + eta^2), eta^2 = 0.01 h^2: the denominator that artificial viscosity (eq. 8),
    laminar viscosity and density diffusion share, computed once per pair."""
    return 1.0 / (r2 + ETA2_FACTOR * h * h)


@jit(inline=True)
def conduction_weight(volume_b, r_dot_grad_w, r2, h, diffusivity):
    """Weight k_ab of eq. (12) so that dT_a/dt = sum_b k_ab (T_a - T_b).

    k_ab = 2 alpha V_b (r_ab . grad_w_ab) / (r_ab^2 + 0.01 h^2)  (Brookshaw 1985; paper eq. 12); k_ab <= 0.
    """
    return 2.0 * diffusivity * volume_b * r_dot_grad_w / (r2 + ETA2_FACTOR * h * h)


@jit(inline=True)
def energy_rate_ab(m_b, p_rho2_a, p_rho2_b, pi_ab, v_ab_dot_grad_w):
    """Summand of the energy equation, paper eq. (5) (Monaghan 1992):

    de_a/dt = 1/2 sum_b m_b (p_a/rho_a^2 + p_b/rho_b^2 + Pi_ab) v_ab . grad_w_ab,

    with ``p_rho2 = p / rho^2`` of each particle.
    """
    return 0.5 * m_b * (p_rho2_a + p_rho2_b + pi_ab) * v_ab_dot_grad_w
