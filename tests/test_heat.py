"""Heat conduction: the SPH Laplacian of the paper's eq. (12) on a field with a known Laplacian,
and the plate's transient against the transient Fourier series."""

from __future__ import annotations

import numpy as np
import pytest

import sphlab
from sphlab.io import list_snapshots, read_particles
from sphlab.kernels import get_kernel
from sphlab.particles import FLUID, Particles
from sphlab.reference.heat import plate_transient
from sphlab.schemes.heat import MIN_RUN, RUN_WEIGHT_RTOL, HeatConduction, conduction_rates, conduction_tables


def lattice_block(n: int, dx: float, origin: float = 0.37) -> np.ndarray:
    c = (np.arange(n) + 0.5) * dx + origin  # off the origin: the linear part of x^2 is not zero
    xx, yy = np.meshgrid(c, c)
    return np.column_stack([xx.ravel(), yy.ravel()])


def conduction_on(x, kernel, h, alpha, T):
    """dT/dt of eq. (12) for the field T on the particles x (all real, no walls)."""
    particles = Particles.create(x, FLUID, rho=1.0, m=1.0, T=0.0)
    particles.m[:] = (x[1, 0] - x[0, 0]) ** 2  # volume dx^2
    empty = np.zeros(0, dtype=np.int64)
    scheme = HeatConduction(kernel=kernel, h=h, diffusivity=alpha, ghost=empty, ghost_image=empty,
                            ghost_offset=np.zeros(0), ghost_scale=np.zeros(0))
    scheme.prepare(particles)
    rate = np.zeros(len(x))
    conduction_rates(T, *scheme.tables.arrays(), rate)
    return rate


def laplacian_factor(kernel_name: str, support_dx: float) -> float:
    """(dT/dt) / (alpha lap T) of eq. (12) in the bulk of a lattice, for T = x^2 + y^2."""
    n, dx = 21, 1.0 / 30
    kernel = get_kernel(kernel_name)
    x = lattice_block(n, dx)
    rate = conduction_on(x, kernel, support_dx * dx / kernel.support, 1.0, x[:, 0] ** 2 + x[:, 1] ** 2)
    return float(rate[(n * n) // 2] / 4.0)  # the centre particle


@pytest.mark.parametrize("kernel_name", ["cubic_spline", "wendland_c2"])
def test_laplacian_of_a_quadratic_field(kernel_name):
    """dT/dt = alpha lap T with T = x^2 + y^2: lap T = 4 everywhere. On a square lattice the
    linear part of T_a - T_b cancels between +- neighbour pairs and what is left of eq. (12) is

        dT/dt = 2 alpha sum_b V_b (-r W'(r)) r^2 / (r^2 + eta^2),   eta^2 = 0.01 h^2,

    so dT/dt / (4 alpha) lies between (div r / 2) (1 - eta^2/dx^2) and div r / 2 (every r >= dx
    and -r W' >= 0), where div r = sum_b V_b (-r W') is 2 up to the lattice quadrature of the
    kernel. Both biases are fixed fractions at a fixed h/dx: here (support 2.5 dx, the plate's)
    they add up to 1.7 % (cubic spline) and 4.9 % (Wendland C2), so 4 alpha within 5 %. A missing
    factor 2, a wrong sign or eta^2 on the wrong side breaks the bracket."""
    n, alpha = 30, 0.7
    dx = 1.0 / n
    kernel = get_kernel(kernel_name)
    radius = 2.5 * dx
    h = radius / kernel.support
    x = lattice_block(n, dx)
    T = x[:, 0] ** 2 + x[:, 1] ** 2
    rate = conduction_on(x, kernel, h, alpha, T)
    lo, hi = x.min(axis=0), x.max(axis=0)
    interior = np.all((x > lo + radius) & (x < hi - radius), axis=1)
    assert interior.sum() >= 400
    # div r on the full lattice of offsets (numpy, from the kernel function alone)
    i, j = np.meshgrid(np.arange(-4, 5), np.arange(-4, 5))
    r = np.hypot(i, j).ravel() * dx
    r = r[(r > 0) & (r < radius)]
    div_r = float(np.sum(-dx * dx * r * np.array([kernel.dwdr(q, h) for q in r])))
    eta2_dx2 = 0.01 * (h / dx) ** 2
    factor = rate[interior] / (4.0 * alpha)
    # round-off of sums of ~20 terms of size T / dx^2 ~ 1e3 with T ~ 2: 1e-9 of the rate
    assert np.all(factor <= div_r / 2 + 1e-9) and np.all(factor >= div_r / 2 * (1 - eta2_dx2) - 1e-9), \
        (factor.min(), factor.max(), div_r, eta2_dx2)
    np.testing.assert_allclose(rate[interior] / alpha, 4.0, rtol=0.05)
    # the same field plus a constant and a linear function has the same Laplacian: eq. (12)
    # sees differences only, and the linear part cancels (round-off: 1e-9)
    rate2 = conduction_on(x, kernel, h, alpha, T + 5.0 - 3.0 * x[:, 0] + 2.0 * x[:, 1])
    np.testing.assert_allclose(rate2[interior], rate[interior], rtol=0, atol=1e-9)
    # near the edges the support is truncated and eq. (12) is no longer a Laplacian: the
    # plate's virtual particles are there to fill it
    edge = np.any((x < lo + 0.5 * dx) | (x > hi - 0.5 * dx), axis=1)
    assert np.all(np.abs(rate[edge] / alpha - 4.0) > 0.2)


@pytest.mark.parametrize("virtual", ["layered", "contour"])
def test_runs_of_equal_offsets_give_the_gathered_sums(virtual):
    """conduction_rates sums the particles whose neighbours lie at the same index offsets, with
    the same weights, a whole run at a time, with one weight per offset (the run's first
    particle's). Every particle's rate must be its own gather over the CSR lists up to the
    weights' spread in a run: |error| <= width * RUN_WEIGHT_RTOL * max|k| * max|T_a - T_b|
    (plus round-off, far smaller). Most of the plate must go through the runs (else the test
    guards nothing), and a rough field catches a wrong offset or weight anywhere; a run whose
    weights differ by more than the tolerance must be gathered instead."""
    case = sphlab.load_case("plate", overrides={"geometry.np": 24, "boundary.virtual": virtual})
    scheme, particles = case.scheme, case.particles
    scheme.prepare(particles)
    T = np.random.default_rng(7).normal(size=particles.n) * 50.0
    tables = scheme.tables
    in_runs = int(np.sum(tables.runs[:, 1] - tables.runs[:, 0]))
    assert in_runs >= 0.6 * len(scheme.rate), (in_runs, len(scheme.rate))
    rate = np.full(len(scheme.rate), np.nan)
    conduction_rates(T, *tables.arrays(), rate)
    gathered = conduction_tables(scheme.start, scheme.index, scheme.weight, min_run=10**9)
    assert len(gathered.runs) == 0
    expected = np.full(len(scheme.rate), np.nan)
    conduction_rates(T, *gathered.arrays(), expected)
    # the gather itself against the CSR lists, in plain Python (the same sums in the same order)
    by_hand = np.array([sum(w * (T[a] - T[b]) for b, w in zip(scheme.index[scheme.start[a]:scheme.start[a + 1]],
                                                              scheme.weight[scheme.start[a]:scheme.start[a + 1]]))
                        for a in range(len(scheme.rate))])
    np.testing.assert_array_equal(expected, by_hand)
    width = int(np.max(np.diff(scheme.start)))
    bound = width * RUN_WEIGHT_RTOL * np.max(np.abs(scheme.weight)) * np.ptp(T)
    assert np.max(np.abs(rate - expected)) <= bound, (np.max(np.abs(rate - expected)), bound)
    # one particle's weights moved by 1e-9: its run is no longer summed as a run
    a = int(tables.runs[len(tables.runs) // 2, 0]) + MIN_RUN
    weight = scheme.weight.copy()
    weight[scheme.start[a]:scheme.start[a + 1]] *= 1 + 1e-9
    moved = conduction_tables(scheme.start, scheme.index, weight)
    assert a in moved.rows and len(moved.rows) > len(tables.rows)


@pytest.fixture(scope="module")
def plate_transients(tmp_path_factory):
    """The default plate (layered ghosts) at the paper's dt, stopped at t = 0.05 s, before steady state,
    at np 20 and 40."""
    runs = {}
    for n in (20, 40):
        # the paper's dt = 1e-5 s: Euler's own error stays far below the spatial error measured here
        case = sphlab.load_case("plate", overrides={"geometry.np": n, "time.t_end": 0.05, "time.dt": 1e-5,
                                                    "steady.tol": 0.0,
                                                    "output.every": 0.05, "output.plots": False,
                                                    "output.vtk": False})
        runs[n] = sphlab.run(case, out=tmp_path_factory.mktemp("plate") / f"np{n}")
    return runs


def test_plate_transient_follows_the_transient_series(plate_transients):
    """At t = 0.05 s (the slowest mode has decayed to exp(-2 pi^2 0.05) = 37 %: far from steady)
    the SPH temperature follows the transient Fourier series.

    Eq. (12) at a fixed h/dx is a Laplacian times a constant factor close to 1 (the test above;
    it does not change with dx), so the SPH plate diffuses with alpha_eff = factor * alpha. With
    alpha_eff the remaining error is the second-order spatial error of the lattice (plus Euler's
    alpha dt / 2 |lap lap T| t, far smaller at dt = 1e-5 s), so from np = 20 to np = 40 it must
    fall by at least 2^1.5. With alpha itself the error at np = 40 must be within the plate's
    acceptance tolerance (sphlab.validate, 0.5 °C)."""
    from sphlab.validate import check_summary
    factor = laplacian_factor("cubic_spline", 2.5)  # the plate's kernel and support
    errors, errors_eff = {}, {}
    for n, result in plate_transients.items():
        m = result.metrics
        assert result.summary["status"] == "ok" and m["t_steady"] is None
        assert m["reference"] == "transient Fourier series"
        assert result.summary["t_end"] == pytest.approx(0.05)
        # the metric against the series, recomputed here from the last snapshot
        _, p = read_particles(list_snapshots(result.run_dir)[-1])
        real = p.kind == FLUID
        x, T = p.x[real], p.T[real]
        wall = np.minimum.reduce([x[:, 0], 1 - x[:, 0], x[:, 1], 1 - x[:, 1]])
        interior = wall > result.case.info["support_radius"]
        T_ref = plate_transient(x[:, 0], x[:, 1], 0.05, T_top=100.0, diffusivity=1.0, T_initial=0.0)
        err = np.abs(T - T_ref)
        assert m["max_abs_error"] == pytest.approx(err.max(), rel=1e-9)
        assert m["max_abs_error_interior"] == pytest.approx(err[interior].max(), rel=1e-9)
        assert T_ref[interior].max() > 30.0  # the heat has spread into the plate
        errors[n] = m["max_abs_error_interior"]
        T_eff = plate_transient(x[:, 0], x[:, 1], 0.05, T_top=100.0, diffusivity=factor, T_initial=0.0)
        errors_eff[n] = float(np.abs(T - T_eff)[interior].max())
        if n == 40:
            checks = check_summary({"case": "plate", **result.case.params}, result.summary)
            assert checks and all(c.passed for c in checks), checks
    assert errors_eff[40] < errors_eff[20] / 2 ** 1.5, (errors_eff, factor)
    assert errors_eff[40] < errors[40], (errors_eff, errors)


def test_the_heat_scheme_times_both_thread_counts_above_its_bound_with_the_same_bits(monkeypatch):
    """Above HEAT_SERIAL_BELOW real particles the heat scheme times its calls on two threads and
    on one (ThreadChooser) and keeps switching; the temperatures must be those of a run on one
    thread bit for bit (every sum is a gather, made by one thread). The bound is lowered here so
    that a small plate takes that path."""
    import numba
    from sphlab.schemes import heat
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one thread only on this machine")

    def temperatures(fixed):
        if fixed:
            monkeypatch.setenv("SPHLAB_THREADS", fixed)
        else:
            monkeypatch.delenv("SPHLAB_THREADS", raising=False)
        case = sphlab.load_case("plate", overrides={"geometry.np": 24})
        scheme, particles = case.scheme, case.particles
        scheme.prepare(particles)
        scheme.set_dt(None)
        t = 0.0
        for _ in range(4 * heat.ThreadChooser.TRIALS + 2):
            _, t = scheme.advance(particles, t, 1.0, 25)
        return particles.T.copy(), scheme.threads

    monkeypatch.setattr(heat, "HEAT_SERIAL_BELOW", 0)
    switching, chooser = temperatures(None)
    assert set(chooser.candidates) == {1, numba.config.NUMBA_NUM_THREADS}
    assert all(len(chooser.per_step[k]) == chooser.TRIALS for k in chooser.candidates)  # both timed
    one_thread, _ = temperatures("1")
    np.testing.assert_array_equal(switching, one_thread)
