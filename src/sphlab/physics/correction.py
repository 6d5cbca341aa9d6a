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

from .._jit import jit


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
def cspm_moment_ab(volume_b, gw0, gw1, rx, ry):
    """One pair of the CSPM moment matrix M_ij = sum_b V_b d_i W_ab (x_b - x_a)_j
    (Chen, Beraun & Carney 1999), with x_b - x_a = -r_ab: returns (M00, M01, M10, M11) of the pair."""
    return -(volume_b * gw0 * rx), -(volume_b * gw0 * ry), -(volume_b * gw1 * rx), -(volume_b * gw1 * ry)


@jit()
def cspm_gradient(x, f, volume, h, w, dwdr, a, neighbours):
    """CSPM gradient of the field ``f`` at particle ``a`` over the listed ``neighbours``:
    M_a^{-1} sum_b V_b (f_b - f_a) grad_w_ab (Chen, Beraun & Carney 1999; reference implementation
    used by the tests, the schemes inline the same sums)."""
    m00 = m01 = m10 = m11 = 0.0
    g0 = g1 = 0.0
    for b in neighbours:
        r0 = x[a, 0] - x[b, 0]
        r1 = x[a, 1] - x[b, 1]
        r = np.sqrt(r0 * r0 + r1 * r1)
        f_over_r = dwdr(r, h) / max(r, 1e-12 * h)
        gw0 = f_over_r * r0
        gw1 = f_over_r * r1
        vb = volume[b]
        d00, d01, d10, d11 = cspm_moment_ab(vb, gw0, gw1, r0, r1)
        m00 += d00
        m01 += d01
        m10 += d10
        m11 += d11
        df = f[b] - f[a]
        g0 += vb * df * gw0
        g1 += vb * df * gw1
    i00, i01, i10, i11 = invert_2x2(m00, m01, m10, m11)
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
