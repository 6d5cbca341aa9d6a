"""The compiled rates of the weakly compressible scheme against a plain NumPy sum over all pairs,
in 2D and 3D, for every kernel: the Adami wall pressure (Adami, Hu & Adams 2012, eq. 27),
continuity (paper eq. 3) with Fourtakas density diffusion, momentum (eq. 4) with Monaghan's
artificial viscosity (eq. 8), Morris's laminar viscosity and gravity, and the energy (eq. 5).

The particles are a still-water tank with its dummy walls, the water jittered and moving at
random, so that every term is of order one. The two sums run over the same pairs in another
order: they agree to round-off (1e-9 of each field's scale allowed; a missing pair, a kernel's
normalisation or a term's factor off changes a field by 1e-3 of its scale or more).
"""

from __future__ import annotations

import numpy as np
import pytest

import sphlab
from sphlab.kernels import KERNELS
from sphlab.particles import FLUID, VIRTUAL


def brute_force_rates(p, prm, kernel, dim, nu):
    """The rates by NumPy over all pairs within the support (the scheme's equations), with the
    laminar viscosity's dynamic viscosity mu = rho0 nu from the case's kinematic ``nu`` (m^2/s)."""
    x, v, m, kind = p.x, p.v, p.m, p.kind
    h = prm.h
    g = np.array([prm.gx, prm.gy, prm.gz][:dim])
    fluid = kind == FLUID
    rho = p.rho.copy()
    pressure = np.where(fluid, prm.b * ((rho / prm.rho0) ** prm.gamma - 1.0), 0.0)
    r_ab = x[:, None, :] - x[None, :, :]
    r = np.sqrt((r_ab ** 2).sum(-1))
    w = np.vectorize(lambda q: kernel.w(q, h, dim))(r)
    dwdr = np.vectorize(lambda q: kernel.dwdr(q, h, dim))(r)
    # Adami wall pressure of the dummy particles, from the fluid (eq. 27), clamped at zero
    walls = kind == VIRTUAL
    wf = w[np.ix_(walls, fluid)]
    sum_w = wf.sum(1)
    gr = r_ab[np.ix_(walls, fluid)] @ g
    p_wall = np.where(sum_w > 0, (wf @ pressure[fluid] + (wf * gr * rho[fluid]).sum(1)) / np.where(sum_w > 0, sum_w, 1), 0.0)
    pressure[walls] = np.maximum(p_wall, 0.0)
    rho[walls] = prm.rho0 * (1.0 + pressure[walls] / prm.b) ** (1.0 / prm.gamma)
    with np.errstate(divide="ignore", invalid="ignore"):
        grad_w = np.where(r[..., None] > 0, (dwdr / np.where(r > 0, r, 1.0))[..., None] * r_ab, 0.0)
    v_ab = v[:, None, :] - v[None, :, :]
    inv_eta = 1.0 / (r ** 2 + 0.01 * h * h)
    v_dot_gw = (v_ab * grad_w).sum(-1)
    r_dot_gw = (r_ab * grad_w).sum(-1)
    mu_ab = h * np.minimum((v_ab * r_ab).sum(-1), 0.0) * inv_eta
    pi_ab = (-prm.alpha * prm.c0 * mu_ab + prm.beta * mu_ab ** 2) / (0.5 * (rho[:, None] + rho[None, :]))
    pr = pressure / rho ** 2
    drho = (m[None, :] * v_dot_gw).sum(1)
    hydro = prm.rho0 / prm.c0 ** 2 * (r_ab @ g)
    both_fluid = fluid[None, :] * 1.0
    drho += (both_fluid * prm.delta * h * prm.c0 * 2.0 * (rho[:, None] - rho[None, :] - hydro) * r_dot_gw * inv_eta
             * (m / rho)[None, :]).sum(1)
    s_ab = m[None, :] * (pr[:, None] + pr[None, :] + pi_ab)
    acc = -(s_ab[..., None] * grad_w).sum(1)
    k_visc = m[None, :] * 2.0 * prm.rho0 * nu * r_dot_gw * inv_eta / (rho[:, None] * rho[None, :])
    acc += (k_visc[..., None] * v_ab).sum(1)
    acc += g
    de = (0.5 * m[None, :] * (pr[:, None] + pr[None, :] + pi_ab) * v_dot_gw).sum(1)
    return {"drho": drho[fluid], "acc": acc[fluid], "de": de[fluid], "p_wall": pressure[walls]}


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kernel_name", list(KERNELS))
def test_compiled_rates_match_a_numpy_sum_over_all_pairs(dim, kernel_name):
    case = sphlab.load_case("tank", overrides={"geometry.dim": dim, "geometry.np": 5 if dim == 3 else 8,
                                               "physics.kernel": kernel_name, "physics.nu": 1e-2,
                                               "physics.artificial_viscosity.beta": 0.5})
    scheme, p = case.scheme, case.particles
    fluid = p.kind == FLUID
    dx = case.info["dx"]
    rng = np.random.default_rng(11)
    p.x[fluid] += rng.uniform(-0.2, 0.2, (int(fluid.sum()), dim)) * dx
    p.v[fluid] = rng.normal(0.0, 0.5, (int(fluid.sum()), dim))
    p.rho[fluid] *= 1.0 + rng.uniform(-0.01, 0.01, int(fluid.sum()))
    expected = brute_force_rates(p, scheme.params, scheme.kernel, dim, nu=1e-2)
    scheme.prepare(p)
    assert scheme.terms & 2 and scheme.terms & 4  # viscosity and density diffusion are compiled in
    out = scheme.evaluate(p)
    got = {"drho": out["drho"][fluid], "acc": out["acc"][fluid], "de": out["de"][fluid],
           "p_wall": p.p[p.kind == VIRTUAL]}
    for name, values in expected.items():
        scale = np.abs(values).max()
        assert scale > 0, name
        np.testing.assert_allclose(got[name], values, rtol=0, atol=1e-9 * scale, err_msg=f"{name}, {dim}D")
