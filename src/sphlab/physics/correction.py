"""Corrective smoothed particle method (CSPM) of Chen, Beraun & Carney (1999).

Near a wall or a free surface the kernel support is truncated and the plain SPH sums lose
consistency. CSPM normalises them:

* density (Chen et al. 1999, eq. 12, the zeroth-order correction):
  rho_a = sum_b m_b W_ab / sum_b V_b W_ab;
* gradient (first-order correction): with M_a = sum_b V_b (x_b - x_a) (x) grad_w_ab,
  grad f_a = M_a^{-1} sum_b V_b (f_b - f_a) grad_w_ab,
  exact for constant and linear fields whatever the particle arrangement.
"""

from __future__ import annotations

import numpy as np

from numba.extending import overload

from .._jit import jit
from ..vectors import add, load, negate, outer, scale, sub, zero_matrix


@jit(inline=True)
def invert_2x2(m00, m01, m10, m11):
    """Inverse of the CSPM moment matrix [[m00, m01], [m10, m11]] (the identity in the bulk).

    Where the matrix is ill-conditioned (a particle whose neighbours lie nearly on a line, such
    as the tip of a surge front, or one with almost no neighbours) the correction would multiply
    the gradient by a huge factor; there the identity is returned, i.e. the uncorrected
    gradient. Criterion: trace > 0.2 and 4 det / trace^2 > 0.2 (eigenvalue ratio above ~0.056).
    """
    det = m00 * m11 - m01 * m10
    trace = m00 + m11
    if trace < 0.2 or 4.0 * det < 0.2 * trace * trace:
        return 1.0, 0.0, 0.0, 1.0
    inv = 1.0 / det
    return m11 * inv, -m01 * inv, -m10 * inv, m00 * inv


@jit(inline=True)
def invert_3x3(m00, m01, m02, m10, m11, m12, m20, m21, m22):
    """Inverse of the 3D CSPM moment matrix (row-major), by its adjugate; the identity where it
    is ill-conditioned, by the rule of :func:`invert_2x2` in three dimensions: trace > 0.3
    (a tenth of the bulk's 3) and 27 det / trace^3 > 0.2 (the product of the eigenvalues against
    the cube of their mean)."""
    c00 = m11 * m22 - m12 * m21
    c01 = m12 * m20 - m10 * m22
    c02 = m10 * m21 - m11 * m20
    det = m00 * c00 + m01 * c01 + m02 * c02
    trace = m00 + m11 + m22
    if trace < 0.3 or 27.0 * det < 0.2 * trace * trace * trace:
        return 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    inv = 1.0 / det
    return (c00 * inv, (m02 * m21 - m01 * m22) * inv, (m01 * m12 - m02 * m11) * inv,
            c01 * inv, (m00 * m22 - m02 * m20) * inv, (m02 * m10 - m00 * m12) * inv,
            c02 * inv, (m01 * m20 - m00 * m21) * inv, (m00 * m11 - m01 * m10) * inv)


def invert_moments(m):
    """The inverse CSPM moment matrix of the row-major matrix ``m`` (4 or 9 entries):
    :func:`invert_2x2` or :func:`invert_3x3`."""
    return invert_2x2(*m) if len(m) == 4 else invert_3x3(*m)


@overload(invert_moments, inline="always")
def _invert_moments(m):
    if m.count == 4:
        return lambda m: invert_2x2(m[0], m[1], m[2], m[3])
    return lambda m: invert_3x3(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8])


@jit(inline=True)
def cspm_moment_ab(volume_b, grad_w, r_ab):
    """One pair of the CSPM moment matrix M_ij = sum_b V_b d_i W_ab (x_b - x_a)_j
    (Chen, Beraun & Carney 1999), with x_b - x_a = -r_ab: the dim x dim matrix of the pair,
    row-major."""
    return negate(outer(scale(volume_b, grad_w), r_ab))


@jit()
def cspm_gradient(x, f, volume, h, w, dwdr, a, neighbours):
    """CSPM gradient of the field ``f`` at particle ``a`` over the listed ``neighbours`` (2D):
    M_a^{-1} sum_b V_b (f_b - f_a) grad_w_ab (Chen, Beraun & Carney 1999; reference implementation
    used by the tests, the schemes inline the same sums)."""
    moments = zero_matrix(2)
    g0 = g1 = 0.0
    for b in neighbours:
        r_ab = sub(load(x, a, 2), load(x, b, 2))
        r = np.sqrt(r_ab[0] * r_ab[0] + r_ab[1] * r_ab[1])
        grad_w = scale(dwdr(r, h) / max(r, 1e-12 * h), r_ab)
        vb = volume[b]
        moments = add(moments, cspm_moment_ab(vb, grad_w, r_ab))
        df = f[b] - f[a]
        g0 += vb * df * grad_w[0]
        g1 += vb * df * grad_w[1]
    i00, i01, i10, i11 = invert_moments(moments)
    return i00 * g0 + i01 * g1, i10 * g0 + i11 * g1


@jit()
def shepard_density(x, m, volume, h, w, a, neighbours):
    """CSPM (zeroth-order) density, Chen, Beraun & Carney (1999, eq. 12):
    sum_b m_b W_ab / sum_b V_b W_ab (reference implementation)."""
    num = 0.0
    den = 0.0
    for b in neighbours:
        r0 = x[a, 0] - x[b, 0]
        r1 = x[a, 1] - x[b, 1]
        wab = w(np.sqrt(r0 * r0 + r1 * r1), h)
        num += m[b] * wab
        den += volume[b] * wab
    return num / den
