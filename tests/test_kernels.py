"""Smoothing kernels: normalisation, derivative, support, compiled dispatch, SPH convergence."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from sphlab.kernels import KERNELS, get_kernel, kernel_dwdr, kernel_w
from sphlab.neighbours import neighbour_lists

NAMES = ("cubic_spline", "lucy_quartic", "new_quartic", "quintic_spline", "wendland_c2")

# Support radius in units of h, and W(0) in units of 1/h^2, from each kernel's primary source.
SUPPORT = {"cubic_spline": 2.0, "lucy_quartic": 1.0, "new_quartic": 2.0, "quintic_spline": 3.0,
           "wendland_c2": 2.0}
W0 = {
    "cubic_spline": 10.0 / (7.0 * math.pi),  # s [2^3/4 - 1] = s
    "lucy_quartic": 5.0 / math.pi,
    "new_quartic": 15.0 / (7.0 * math.pi) * 2.0 / 3.0,
    "quintic_spline": 7.0 / (478.0 * math.pi) * (3.0**5 - 6.0 * 2.0**5 + 15.0),
    "wendland_c2": 7.0 / (4.0 * math.pi),
}

H_VALUES = (1.0, 0.37, 0.0125)  # h = 1, and two scales that exercise the 1/h^2 and 1/h^3 factors


def w_array(kernel, r, h):
    return np.array([kernel.w(float(ri), h) for ri in np.ravel(r)]).reshape(np.shape(r))


def dwdr_array(kernel, r, h):
    return np.array([kernel.dwdr(float(ri), h) for ri in np.ravel(r)]).reshape(np.shape(r))


def radial_integral(kernel, h, weight, points=12):
    """2 pi * integral_0^R W(r) weight(r) r dr, Gauss-Legendre on each piece between the knots
    q = 0, 1, 2, ... (W is one polynomial on each piece, so the rule is exact for polynomial
    weights of low degree and spectrally accurate for smooth ones)."""
    nodes, wts = np.polynomial.legendre.leggauss(points)
    knots = np.arange(0.0, kernel.support + 0.5) * h
    total = 0.0
    for a, b in zip(knots[:-1], knots[1:]):
        r = 0.5 * (b - a) * nodes + 0.5 * (a + b)
        total += 0.5 * (b - a) * np.sum(wts * w_array(kernel, r, h) * weight(r) * r)
    return 2.0 * math.pi * total


# -- registry -------------------------------------------------------------------------------------

def test_registry_names_codes_and_supports():
    assert tuple(KERNELS) == NAMES
    for code, (name, k) in enumerate(KERNELS.items()):
        assert k.name == name
        assert k.code == code  # the compiled loops dispatch on this index (kernel_w)
        assert k.support == SUPPORT[name]
        assert k.radius(0.5) == SUPPORT[name] * 0.5
        assert k.reference
        assert get_kernel(name) is k


def test_unknown_kernel_is_a_clear_error():
    with pytest.raises(ValueError) as info:
        get_kernel("gaussian")
    message = str(info.value)
    assert "'gaussian'" in message
    for name in NAMES:  # the message lists every accepted name
        assert name in message
    assert "\n" not in message


# -- each kernel ----------------------------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("h", H_VALUES)
def test_normalised_over_the_plane(name, h):
    # W is a polynomial of degree <= 5 in r on each piece, so 12-point Gauss-Legendre is exact;
    # only rounding remains (~1e-15), and 1e-12 leaves room for fastmath reassociation.
    assert radial_integral(KERNELS[name], h, lambda r: 1.0) == pytest.approx(1.0, rel=0, abs=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_value_at_origin(name):
    for h in H_VALUES:
        # closed-form W(0); rel 1e-14: a few roundings of a handful of operations
        assert KERNELS[name].w(0.0, h) == pytest.approx(W0[name] / h**2, rel=1e-14)
        assert KERNELS[name].dwdr(0.0, h) == 0.0  # smooth at the centre: exactly zero slope


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("h", H_VALUES)
def test_derivative_matches_central_difference(name, h):
    k = KERNELS[name]
    r = np.linspace(1e-3, k.support + 0.25, 401) * h  # crosses every knot and the support edge
    delta = 1e-5 * h
    fd = (w_array(k, r + delta, h) - w_array(k, r - delta, h)) / (2.0 * delta)
    exact = dwdr_array(k, r, h)
    scale = np.max(np.abs(exact))
    # truncation delta^2/6 |W'''| ~ 1e-10 scale and rounding eps W/delta ~ 1e-11 scale; a wrong
    # coefficient or power would be off by >= 1e-3 scale, so 1e-7 separates the two cleanly.
    np.testing.assert_allclose(fd, exact, rtol=0, atol=1e-7 * scale)


@pytest.mark.parametrize("name", [n for n in NAMES if n != "new_quartic"])
def test_non_negative(name):
    k = KERNELS[name]
    for h in H_VALUES:
        r = np.linspace(0.0, k.support + 0.5, 2001) * h
        assert np.all(w_array(k, r, h) >= 0.0)  # exact: each form is a sum of clamped powers >= 0


def test_new_quartic_negative_lobe_as_published():
    """Liu, Liu & Lam's quartic (2/3 - 9/8 q^2 + 19/24 q^3 - 5/32 q^4) = (2-q)^2 (16+16q-15q^2)/96
    is negative for q0 < q < 2, q0 = (8 + 4 sqrt 19)/15, with its minimum -19/12000 at q = 1.8."""
    k = KERNELS["new_quartic"]
    s = 15.0 / (7.0 * math.pi)
    q0 = (8.0 + 4.0 * math.sqrt(19.0)) / 15.0
    q = np.linspace(0.0, 2.0, 2001)
    w = w_array(k, q, 1.0)
    assert np.all(w[q < q0 - 1e-9] > 0.0)  # exact sign (1e-9 keeps clear of the root's rounding)
    assert np.all(w[(q > q0 + 1e-9) & (q < 2.0)] < 0.0)
    # rel 1e-12: the factored form loses a few ulps to cancellation in 16 + 16q - 15q^2 near q0
    assert k.w(1.8, 1.0) == pytest.approx(-19.0 / 12000.0 * s, rel=1e-12)
    assert abs(k.dwdr(1.8, 1.0)) <= 1e-15 * s  # the minimum: zero slope up to rounding


@pytest.mark.parametrize("name", NAMES)
def test_zero_at_and_beyond_support(name):
    k = KERNELS[name]
    for h in H_VALUES:
        # at the support radius and beyond: exactly zero (branch-free clamping, the pair loops
        # rely on it); from 1e-12 above the radius so that r/h rounds to q >= support
        r = k.support * h * np.concatenate([[1.0 + 1e-12, 1.0 + 1e-6, 1.5, 2.0, 10.0, 1e6]])
        assert np.all(w_array(k, r, h) == 0.0)
        assert np.all(dwdr_array(k, r, h) == 0.0)
    assert k.w(float(k.support), 1.0) == 0.0  # q exactly at the support (h = 1: no rounding)
    assert k.dwdr(float(k.support), 1.0) == 0.0


@pytest.mark.parametrize("name", NAMES)
def test_compiled_dispatch_matches_python(name):
    k = KERNELS[name]
    rng = np.random.default_rng(7)
    for h in H_VALUES:
        r = np.concatenate([np.linspace(0.0, k.support + 0.5, 301), rng.uniform(0, k.support, 200)]) * h
        scale_w = W0[name] / h**2
        for ri in r:
            ri = float(ri)
            w_py = k.w.py_func(ri, h)  # the formula run as plain Python
            dw_py = k.dwdr.py_func(ri, h)
            # fastmath may fuse/reorder a few operations: a few ulps of the kernel's scale W(0)
            # (and W(0)/h for the slope)
            assert kernel_w(k.code, ri, h) == pytest.approx(w_py, rel=0, abs=1e-14 * scale_w)
            assert kernel_dwdr(k.code, ri, h) == pytest.approx(dw_py, rel=0, abs=1e-14 * scale_w / h)
            assert k.w(ri, h) == pytest.approx(w_py, rel=0, abs=1e-14 * scale_w)


# -- SPH interpolation converges at second order ---------------------------------------------------

@numba.njit(cache=False)
def _sph_interpolate(x, f, volume, start, index, code, h):
    """f_a = sum_b V_b f_b W_ab, self term included (the neighbour lists exclude a itself)."""
    out = np.empty(x.shape[0])
    w0 = kernel_w(code, 0.0, h)
    for a in range(x.shape[0]):
        acc = volume * f[a] * w0
        for k in range(start[a], start[a + 1]):
            b = index[k]
            d0 = x[a, 0] - x[b, 0]
            d1 = x[a, 1] - x[b, 1]
            acc += volume * f[b] * kernel_w(code, math.sqrt(d0 * d0 + d1 * d1), h)
        out[a] = acc
    return out


def _field(x):
    return np.sin(2.0 * math.pi * x[:, 0]) * np.cos(2.0 * math.pi * x[:, 1])


def _bessel_j0(z, n=64):
    """J0(z) = (1/pi) int_0^pi cos(z sin t) dt; the trapezoid rule on this periodic integrand
    converges exponentially (n = 64 is exact to rounding for z < 10)."""
    t = np.pi * np.arange(n) / n
    return np.mean(np.cos(np.multiply.outer(z, np.sin(t))), axis=-1)


# Support radius in units of dx for each kernel: a ratio at which the lattice sum of W reproduces
# the integral of W to ~1e-5 (the lattice error of the zeroth moment depends only on h/dx, so at a
# poor ratio it is a constant floor that stops convergence); 50 to 110 neighbours.
SUPPORT_DX = {"cubic_spline": 4.0, "lucy_quartic": 4.75, "new_quartic": 3.75, "quintic_spline": 3.0,
              "wendland_c2": 6.0}


@pytest.mark.parametrize("name", NAMES)
def test_sph_interpolation_is_second_order(name):
    """The SPH interpolant of a smooth field on a lattice at fixed h/dx converges like h^2.

    The error is the smoothing error of the continuous interpolant, int W(x-y) f(y) dy - f(x) =
    (W^(k) - 1) f for this Fourier mode, which is -(k h)^2 M2 / 4 + O(h^4) with M2 the second
    moment of W (first moments vanish by symmetry), plus the lattice (quadrature) error, which is
    tiny at these h/dx. So the observed order tends to 2; >= 1.8 allows the O(h^4) term at the
    coarsest level. The smoothing error is also checked against its analytical value W^(k) - 1.
    """
    k = KERNELS[name]
    wavenumber = 2.0 * math.pi * math.sqrt(2.0)
    errors = []
    for n in (24, 48, 96, 192):  # dx halves three times
        dx = 1.0 / n
        c = (np.arange(n) + 0.5) * dx
        xx, yy = np.meshgrid(c, c)
        x = np.column_stack([xx.ravel(), yy.ravel()])
        radius = SUPPORT_DX[name] * dx
        h = radius / k.support
        start, index = neighbour_lists(x, radius, "grid")
        f = _field(x)
        f_sph = _sph_interpolate(x, f, dx * dx, start, index, k.code, h)
        wall = np.minimum.reduce([x[:, 0], 1.0 - x[:, 0], x[:, 1], 1.0 - x[:, 1]])
        interior = wall > radius  # full kernel support inside the lattice
        errors.append(np.max(np.abs(f_sph - f)[interior]))
        # analytical smoothing factor W^(k) = 2 pi int W(r) J0(k r) r dr
        w_hat = radial_integral(k, h, lambda r: _bessel_j0(wavenumber * r), points=24)
        smoothing_only = np.max(np.abs(f_sph - w_hat * f)[interior])
        # what is left after the analytical smoothing error is the lattice error: at these h/dx
        # it is below a quarter of the total (it is ~1e-5 against 1e-3 .. 1e-1)
        assert smoothing_only <= 0.25 * errors[-1], (n, smoothing_only, errors[-1])
    errors = np.array(errors)
    order = np.log2(errors[:-1] / errors[1:])
    assert np.all(order >= 1.8), (name, errors, order)


@pytest.mark.parametrize("name", list(KERNELS))
def test_every_kernel_integrates_to_one_in_3d(name):
    """int W(r, h) 4 pi r^2 dr = 1 with the 3D normalisation (trapezoid rule on 200,001 points
    over the support: error below 1e-8), and dW/dr is the derivative of W (central differences,
    1e-6 of its largest value)."""
    kernel = KERNELS[name]
    h = 0.7
    r = np.linspace(0.0, kernel.radius(h), 200_001)
    w = np.array([kernel.w.py_func(q, h, 3) for q in r])
    assert np.trapezoid(4.0 * np.pi * r * r * w, r) == pytest.approx(1.0, abs=1e-8)
    dw = np.array([kernel.dwdr.py_func(q, h, 3) for q in r[1:-1:1000]])
    numeric = np.gradient(w, r)[1:-1:1000]
    np.testing.assert_allclose(dw, numeric, rtol=0, atol=1e-6 * np.abs(dw).max())
