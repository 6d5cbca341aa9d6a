"""Momentum equation (paper eq. 4): the pressure and artificial-viscosity part of each pair, in
the symmetric form or with the CSPM pressure gradient."""

from __future__ import annotations

from .._jit import jit
from ..vectors import divide, matvec, negate


@jit(inline=True)
def pressure_ab(m_b, p_rho2_a, p_rho2_b, pi_ab):
    """Coefficient s_ab of the symmetric pressure term of paper eq. (4) (Monaghan 1992):

        dv_a/dt = - sum_b m_b (p_a/rho_a^2 + p_b/rho_b^2 + Pi_ab) grad_w_ab = - sum_b s_ab grad_w_ab

    with ``p_rho2 = p / rho^2`` of each particle (computed once per particle, not per pair).

    The pair forces are antisymmetric, so linear momentum is conserved exactly.
    """
    return m_b * (p_rho2_a + p_rho2_b + pi_ab)


@jit(inline=True)
def momentum_ab(m_b, p_rho2_a, p_rho2_b, pi_ab, cspm, volume_b, p_a, p_b):
    """One pair of paper eq. (4): returns (s_ab, q_ab), with dv_a/dt = - sum_b s_ab grad_w_ab.

    Symmetric form (``cspm`` False): s_ab = m_b (p_a/rho_a^2 + p_b/rho_b^2 + Pi_ab), q_ab = 0.
    With the CSPM pressure gradient (Chen, Beraun & Carney 1999) the pressure leaves s_ab
    (s_ab = m_b Pi_ab) for q_ab = V_b (p_b - p_a), whose sum q_a = sum_b q_ab grad_w_ab is
    corrected by :func:`cspm_pressure_acceleration`."""
    if cspm:
        return m_b * pi_ab, volume_b * (p_b - p_a)
    return pressure_ab(m_b, p_rho2_a, p_rho2_b, pi_ab), 0.0


@jit(inline=True)
def cspm_pressure_acceleration(moments_inv, q_a, rho_a):
    """The CSPM pressure part of paper eq. (4): -M_a^{-1} q_a / rho_a, with the inverse moment
    matrix M_a^{-1} (row-major; Chen, Beraun & Carney 1999) and q_a = sum_b V_b (p_b - p_a) grad_w_ab."""
    return divide(negate(matvec(moments_inv, q_a)), rho_a)
