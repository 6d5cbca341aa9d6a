"""The gauges of SPHERIC Test 2 read from the particles: water heights on vertical lines and
pressures on the box's faces.

* **Height** on the vertical line through (x_g, y_g): the line integral of the fluid's SPH volume
  fraction, H = integral over z of sum_b V_b W(|x - x_b|) dz = sum_b V_b integral W dz, taken
  through the floor (the kernel's part below it counts), so that a layer of depth d reads d
  whatever the wall truncates, and a single layer of particles reads its own thickness. Water
  thrown above the gauge counts as the wetted gauge counts it.
* **Pressure** at a point on a face: what a dummy wall particle at the sensor would carry, the
  Adami et al. (2012, eq. 27) extrapolation of the fluid within the support to the face,
  p_s = sum_b (p_b + rho_b g . (x_s - x_b)) W_sb / sum_b W_sb. It reads the face itself, with no
  gap for the wall model and no offset that could land inside the box at another resolution.
  Where the fluid's volume fraction at the sensor, sum_b V_b W_sb, is below
  :data:`DRY_FRACTION` (a half-space of water gives 0.5), the sensor is dry and reads 0.
  Negative pressures are kept: they are part of the signal.
"""

from __future__ import annotations

import numpy as np

from ..._jit import jit
from ...kernels import kernel_w

DRY_FRACTION = 0.1
LINE_POINTS = 32  # midpoints of the integral of W along a chord of the support


@jit()
def line_heights(x, volume, gauges, h, radius, kernel):
    """Water height (m) on the vertical line through each of ``gauges`` (k, 2): the sum over
    the fluid particles (positions ``x``, volumes ``volume``) of V_b times the integral of W
    along the line's chord through the particle's support (midpoint rule)."""
    out = np.zeros(gauges.shape[0])
    r2_max = radius * radius
    for g in range(gauges.shape[0]):
        total = 0.0
        for b in range(x.shape[0]):
            dxg = x[b, 0] - gauges[g, 0]
            dyg = x[b, 1] - gauges[g, 1]
            rho2 = dxg * dxg + dyg * dyg
            if rho2 >= r2_max:
                continue
            half = np.sqrt(r2_max - rho2)
            step = 2.0 * half / LINE_POINTS
            chord = 0.0
            for k in range(LINE_POINTS):
                zeta = -half + (k + 0.5) * step
                chord += kernel_w(kernel, np.sqrt(rho2 + zeta * zeta), h, 3)
            total += volume[b] * chord * step
        out[g] = total
    return out


@jit()
def face_pressures(x, p, rho, volume, sensors, gravity_z, h, radius, kernel, dry_fraction):
    """Pressure (Pa) at each of ``sensors`` (k, 3): Adami's extrapolation of the fluid's
    pressure to the point, or 0 where the fluid's volume fraction there is below ``dry_fraction``."""
    out = np.zeros(sensors.shape[0])
    r2_max = radius * radius
    for s in range(sensors.shape[0]):
        sum_w = 0.0
        sum_pw = 0.0
        fraction = 0.0
        for b in range(x.shape[0]):
            d0 = sensors[s, 0] - x[b, 0]
            d1 = sensors[s, 1] - x[b, 1]
            d2 = sensors[s, 2] - x[b, 2]
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            if r2 >= r2_max:
                continue
            w = kernel_w(kernel, np.sqrt(r2), h, 3)
            sum_w += w
            sum_pw += (p[b] + rho[b] * gravity_z * d2) * w  # g . (x_s - x_b), g along z
            fraction += volume[b] * w
        out[s] = sum_pw / sum_w if fraction >= dry_fraction and sum_w > 0.0 else 0.0
    return out
