"""Smoothing kernels W(r, h) and dW/dr in two and three dimensions.

Every kernel is written branch-free (clamped to zero beyond its support with ``max``), so that a
pair loop over candidate neighbours needs no ``if``: a pair beyond the support contributes exactly
zero. ``q = r / h``; each kernel's support radius is ``support * h``.

The paper's Table 1 is garbled in print: forms and 2D normalisations are taken from the primary
sources cited in each docstring, and ``tests/test_kernels.py`` checks that each integrates to one
in both dimensions. A kernel is one shape of q and a normalisation per dimension (``dim``, 2 by
default; a compile-time constant of the compiled loops), sigma_d / h^d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from ._jit import jit

PI = math.pi


@jit(inline=True)
def cubic_spline_w(r, h, dim=2):
    """Cubic B-spline, support 2h (Monaghan & Lattanzio 1985; Liu & Liu 2003, eq. 3.6).

    W = s [(2-q)^3/4 - (1-q)^3]  (terms clamped at zero), s = 10 / (7 pi h^2) in 2D, 1 / (pi h^3) in 3D.
    """
    q = r / h
    t2 = max(0.0, 2.0 - q)
    t1 = max(0.0, 1.0 - q)
    if dim == 2:
        return 10.0 / (7.0 * PI * h * h) * (0.25 * t2 * t2 * t2 - t1 * t1 * t1)
    return 1.0 / (PI * h * h * h) * (0.25 * t2 * t2 * t2 - t1 * t1 * t1)


@jit(inline=True)
def cubic_spline_dwdr(r, h, dim=2):
    """dW/dr of the cubic B-spline: s/h [-3/4 (2-q)^2 + 3 (1-q)^2]."""
    q = r / h
    t2 = max(0.0, 2.0 - q)
    t1 = max(0.0, 1.0 - q)
    if dim == 2:
        return 10.0 / (7.0 * PI * h * h * h) * (-0.75 * t2 * t2 + 3.0 * t1 * t1)
    return 1.0 / (PI * h * h * h * h) * (-0.75 * t2 * t2 + 3.0 * t1 * t1)


@jit(inline=True)
def lucy_quartic_w(r, h, dim=2):
    """Lucy's quartic, support h (Lucy 1977): W = s (1 + 3q)(1 - q)^3, s = 5/(pi h^2) in 2D,
    105/(16 pi h^3) in 3D."""
    q = r / h
    t = max(0.0, 1.0 - q)
    if dim == 2:
        return 5.0 / (PI * h * h) * (1.0 + 3.0 * q) * t * t * t
    return 105.0 / (16.0 * PI * h * h * h) * (1.0 + 3.0 * q) * t * t * t


@jit(inline=True)
def lucy_quartic_dwdr(r, h, dim=2):
    """dW/dr of Lucy's quartic: -12 s/h q (1 - q)^2."""
    q = r / h
    t = max(0.0, 1.0 - q)
    if dim == 2:
        return -60.0 / (PI * h * h * h) * q * t * t
    return -1260.0 / (16.0 * PI * h * h * h * h) * q * t * t


@jit(inline=True)
def new_quartic_w(r, h, dim=2):
    """The "new quartic" of Liu, Liu & Lam (2003), support 2h.

    W = s (2/3 - 9/8 q^2 + 19/24 q^3 - 5/32 q^4) for q <= 2, s = 15 / (7 pi h^2) in 2D, 315 / (208 pi h^3) in
    3D. The polynomial
    has a double root at q = 2; it is evaluated in the factored form s (2-q)^2 (16 + 16q - 15q^2)/96
    so that it is exactly zero at and beyond the support (the expanded form leaves a rounding
    residue of ~1e-16 s there). As published, W is slightly negative for 1.6957 < q < 2
    (minimum -19/12000 s at q = 1.8, 0.24 % of W(0)).
    """
    q = min(r / h, 2.0)
    t = 2.0 - q
    if dim == 2:
        return 15.0 / (7.0 * PI * h * h) * t * t * (16.0 + 16.0 * q - 15.0 * q * q) / 96.0
    return 315.0 / (208.0 * PI * h * h * h) * t * t * (16.0 + 16.0 * q - 15.0 * q * q) / 96.0


@jit(inline=True)
def new_quartic_dwdr(r, h, dim=2):
    """dW/dr of the new quartic: s/h (-9/4 q + 19/8 q^2 - 5/8 q^3) = -s/h q (2-q) (9-5q) / 8."""
    q = min(r / h, 2.0)
    if dim == 2:
        return -15.0 / (7.0 * PI * h * h * h) * q * (2.0 - q) * (9.0 - 5.0 * q) / 8.0
    return -315.0 / (208.0 * PI * h * h * h * h) * q * (2.0 - q) * (9.0 - 5.0 * q) / 8.0


@jit(inline=True)
def quintic_spline_w(r, h, dim=2):
    """Quintic spline, support 3h (Morris 1996; Morris, Fox & Zhu 1997).

    W = s [(3-q)^5 - 6 (2-q)^5 + 15 (1-q)^5]  (terms clamped at zero), s = 7 / (478 pi h^2) in 2D, 1 / (120 pi h^3) in 3D.
    """
    q = r / h
    t3 = max(0.0, 3.0 - q)
    t2 = max(0.0, 2.0 - q)
    t1 = max(0.0, 1.0 - q)
    if dim == 2:
        return 7.0 / (478.0 * PI * h * h) * (t3**5 - 6.0 * t2**5 + 15.0 * t1**5)
    return 1.0 / (120.0 * PI * h * h * h) * (t3**5 - 6.0 * t2**5 + 15.0 * t1**5)


@jit(inline=True)
def quintic_spline_dwdr(r, h, dim=2):
    """dW/dr of the quintic spline: -5 s/h [(3-q)^4 - 6 (2-q)^4 + 15 (1-q)^4]."""
    q = r / h
    t3 = max(0.0, 3.0 - q)
    t2 = max(0.0, 2.0 - q)
    t1 = max(0.0, 1.0 - q)
    if dim == 2:
        return -35.0 / (478.0 * PI * h * h * h) * (t3**4 - 6.0 * t2**4 + 15.0 * t1**4)
    return -5.0 / (120.0 * PI * h * h * h * h) * (t3**4 - 6.0 * t2**4 + 15.0 * t1**4)


@jit(inline=True)
def wendland_c2_w(r, h, dim=2):
    """Wendland C2, support 2h (Wendland 1995; Dehnen & Aly 2012): W = s (1-q/2)^4 (2q+1), s = 7/(4 pi h^2) in 2D,
    21/(16 pi h^3) in 3D."""
    q = r / h
    t = max(0.0, 1.0 - 0.5 * q)
    if dim == 2:
        return 7.0 / (4.0 * PI * h * h) * t * t * t * t * (2.0 * q + 1.0)
    return 21.0 / (16.0 * PI * h * h * h) * t * t * t * t * (2.0 * q + 1.0)


@jit(inline=True)
def wendland_c2_dwdr(r, h, dim=2):
    """dW/dr of Wendland C2: -5 s/h q (1-q/2)^3."""
    q = r / h
    t = max(0.0, 1.0 - 0.5 * q)
    if dim == 2:
        return -35.0 / (4.0 * PI * h * h * h) * q * t * t * t
    return -105.0 / (16.0 * PI * h * h * h * h) * q * t * t * t


@jit(inline=True)
def kernel_w(code, r, h, dim=2):
    """W(r, h) in ``dim`` dimensions of the kernel with index ``code`` (the order of KERNELS).

    The compiled loops take the kernel as this integer, resolved once at set-up: Numba cannot
    cache a parallel loop that takes a compiled function as an argument, and a well-predicted
    branch costs next to nothing.
    """
    if code == 0:
        return cubic_spline_w(r, h, dim)
    if code == 1:
        return lucy_quartic_w(r, h, dim)
    if code == 2:
        return new_quartic_w(r, h, dim)
    if code == 3:
        return quintic_spline_w(r, h, dim)
    return wendland_c2_w(r, h, dim)


@jit(inline=True)
def kernel_dwdr(code, r, h, dim=2):
    """dW/dr in ``dim`` dimensions of the kernel with index ``code`` (see :func:`kernel_w`)."""
    if code == 0:
        return cubic_spline_dwdr(r, h, dim)
    if code == 1:
        return lucy_quartic_dwdr(r, h, dim)
    if code == 2:
        return new_quartic_dwdr(r, h, dim)
    if code == 3:
        return quintic_spline_dwdr(r, h, dim)
    return wendland_c2_dwdr(r, h, dim)


@dataclass(frozen=True)
class Kernel:
    """A smoothing kernel: its name, support radius in units of h, and compiled W and dW/dr
    (``w(r, h, dim=2)``, ``dwdr(r, h, dim=2)``)."""

    name: str
    code: int  # index used by the compiled loops (see kernel_w)
    support: float
    w: Callable
    dwdr: Callable
    reference: str

    def radius(self, h: float) -> float:
        """Support radius (m) for smoothing length h."""
        return self.support * h


KERNELS: dict[str, Kernel] = {
    k.name: k
    for k in (
        Kernel("cubic_spline", 0, 2.0, cubic_spline_w, cubic_spline_dwdr,
               "Monaghan & Lattanzio 1985; Liu & Liu 2003"),
        Kernel("lucy_quartic", 1, 1.0, lucy_quartic_w, lucy_quartic_dwdr, "Lucy 1977"),
        Kernel("new_quartic", 2, 2.0, new_quartic_w, new_quartic_dwdr, "Liu, Liu & Lam 2003"),
        Kernel("quintic_spline", 3, 3.0, quintic_spline_w, quintic_spline_dwdr,
               "Morris 1996; Morris, Fox & Zhu 1997"),
        Kernel("wendland_c2", 4, 2.0, wendland_c2_w, wendland_c2_dwdr, "Wendland 1995"),
    )
}


def get_kernel(name: str) -> Kernel:
    try:
        return KERNELS[name]
    except KeyError:
        raise ValueError(f"unknown kernel {name!r}; accepted: {', '.join(KERNELS)}") from None
