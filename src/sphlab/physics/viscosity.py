"""Viscosity terms."""

from __future__ import annotations

from .._jit import jit


@jit(inline=True)
def monaghan_pi_ab(v_ab_dot_r_ab, inv_r2_eta2, h, c_mean, rho_mean, alpha, beta):
    """Monaghan artificial viscosity, paper eq. (8) (Monaghan & Gingold 1983; Monaghan 1992):

        Pi_ab = (-alpha c_ab mu_ab + beta mu_ab^2) / rho_ab   if v_ab . r_ab < 0, else 0
        mu_ab = h v_ab . r_ab / (r_ab^2 + 0.01 h^2)

    with c_ab, rho_ab the means of the pair; ``inv_r2_eta2`` = 1 / (r_ab^2 + 0.01 h^2)
    (:func:`~sphlab.physics.energy.inv_r2_eta2`). Written branch-free: mu_ab is clamped at zero.
    """
    mu = h * min(v_ab_dot_r_ab, 0.0) * inv_r2_eta2
    return (-alpha * c_mean * mu + beta * mu * mu) / rho_mean


@jit(inline=True)
def morris_viscosity_ab(m_b, mu_a, mu_b, rho_a, rho_b, r_dot_grad_w, inv_r2_eta2):
    """Laminar viscosity of Morris, Fox & Zhu (1997, eq. 8), the viscous part of paper eq. (4):

        dv_a/dt += sum_b m_b (mu_a + mu_b) (r_ab . grad_w_ab) / (rho_a rho_b (r_ab^2 + 0.01 h^2)) v_ab

    Returns the coefficient of v_ab; ``inv_r2_eta2`` = 1 / (r_ab^2 + 0.01 h^2).
    """
    return m_b * (mu_a + mu_b) * r_dot_grad_w * inv_r2_eta2 / (rho_a * rho_b)
