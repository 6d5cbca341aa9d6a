"""Equations of state.

Tait equation (paper eqs. 19-20; Monaghan 1994, Batchelor 1967):

    p = B [(rho / rho0)^gamma - 1],   B = rho0 c0^2 / gamma

so that the speed of sound at rho0 is c0. The paper gives B directly (0.85e5 Pa for the dam break).

Modified pressure (paper eqs. 15-18): the momentum equation is written for the pressure that
remains after the hydrostatic part rho0 g (H - y) is removed, P = p - rho0 g (H - y); gravity then
drops out of the momentum equation, and the Tait equation gives P from the density deviation.
A tank at rest, with rho = rho0 everywhere, has P = 0 and no force on any particle.
"""

from __future__ import annotations

from .._jit import jit


def tait_b(rho0: float, c0: float, gamma: float) -> float:
    """B = rho0 c0^2 / gamma (paper eq. 20)."""
    return rho0 * c0 * c0 / gamma


def tait_c0(rho0: float, b: float, gamma: float) -> float:
    """Reference speed of sound c0 = sqrt(gamma B / rho0): paper eq. (20) solved for c0."""
    return (gamma * b / rho0) ** 0.5


@jit(inline=True)
def tait_pressure(rho, rho0, b, gamma):
    """p = B [(rho/rho0)^gamma - 1] (paper eq. 19). gamma = 7 (water) by multiplications."""
    ratio = rho / rho0
    if gamma == 7.0:
        r2 = ratio * ratio
        return b * (r2 * r2 * r2 * ratio - 1.0)
    return b * (ratio ** gamma - 1.0)


@jit(inline=True)
def tait_density(p, rho0, b, gamma):
    """rho = rho0 (1 + p/B)^(1/gamma): the Tait equation (paper eq. 19) solved for rho."""
    return rho0 * (1.0 + p / b) ** (1.0 / gamma)


def pressure_from_modified(modified_pressure, rho0_g: float, depth_h: float, y):
    """p = P + rho0 g (H - y): the pressure from the modified pressure P of paper eq. (15)
    (``rho0_g`` = rho0 |g|, ``depth_h`` = H, the height of the free surface, ``y`` the heights)."""
    return modified_pressure + rho0_g * (depth_h - y)
