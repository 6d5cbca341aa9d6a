"""The divergence guard's first check, compiled (:func:`state_is_sound`); a module of its own, so
that the messages of :mod:`.guard` can change without changing the compiled sources (whose hash
names the kernel cache, :mod:`sphlab._jit`)."""

from __future__ import annotations

import numpy as np

from .._jit import jit
from ..particles import FLUID


@jit()
def state_is_sound(x, v, rho, p, T, kind, lower, upper, rho_lo, rho_hi):
    """True if every value is finite, every fluid particle inside [lower, upper] and its density
    within [rho_lo, rho_hi]: the checks of :func:`.guard.find_divergence` in one compiled pass, which
    the NumPy ones that say what and where follow only when it fails."""
    sound = True
    for a in range(x.shape[0]):
        finite = np.isfinite(rho[a]) and np.isfinite(p[a]) and np.isfinite(T[a])
        for d in range(x.shape[1]):
            finite = finite and np.isfinite(x[a, d]) and np.isfinite(v[a, d])
        sound = sound and finite
        if kind[a] == FLUID:
            for d in range(x.shape[1]):
                sound = sound and lower[d] <= x[a, d] <= upper[d]
            sound = sound and rho_lo <= rho[a] <= rho_hi
    return sound
