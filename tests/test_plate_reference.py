"""The plate's steady reference is the Fourier series summed to convergence, and the metrics use it.

The paper's 90-term series has an error of its own near the heated side: its terms decay as
exp(-n pi d) / n at a distance d (in plate sides) from it, so at the particle next to the hot
corner of a 90 x 90 lattice (d = 1/180) 90 terms leave 3.7 degC. The converged evaluation
(closed form plus a fast remainder, :func:`sphlab.reference.heat.plate_steady`) is checked here
against long direct sums, where the direct sum is itself converged.
"""

from __future__ import annotations

import numpy as np
import pytest

import sphlab
from sphlab.cases.plate.case import PlateCase, lattice
from sphlab.io import list_snapshots, read_particles
from sphlab.particles import FLUID
from sphlab.reference.heat import plate_steady

NP = 90
DX = 1.0 / NP
CORNER = (0.5 * DX, 1.0 - 0.5 * DX)  # the real particle next to the hot (top-left) corner


def direct_tail_bound(d: float, n_terms: int, T_side: float = 100.0) -> float:
    """Bound of the terms a direct sum of n_terms leaves out at distance d from the heated side:
    sum_{n > N, odd} (4 T/(n pi)) exp(-n pi d) <= (4 T/(N pi)) exp(-(N+1) pi d)/(1 - exp(-2 pi d))."""
    return 4 * T_side / (n_terms * np.pi) * np.exp(-(n_terms + 1) * np.pi * d) / (-np.expm1(-2 * np.pi * d))


def test_converged_series_at_the_hot_corner_particle():
    n_long = 400_001
    # the long direct sum is converged there: its tail is below 1e-300 degC
    assert direct_tail_bound(0.5 * DX, n_long) < 1e-300
    T_conv = plate_steady(*CORNER)
    T_long = plate_steady(*CORNER, n_terms=n_long)
    # tolerance: rounding of the long sum (2e5 terms of up to 4 T/pi = 127 degC, each to ~1e-14
    # relative, random signs) is ~1e-11 degC; 1e-9 leaves a margin and is far below any SPH error
    assert T_conv == pytest.approx(T_long, abs=1e-9)
    # and the paper's 90-term series is 3.7 degC off at that particle (what the metrics used to see)
    assert abs(plate_steady(*CORNER, n_terms=90) - T_conv) == pytest.approx(3.738, abs=1e-3)


def test_converged_series_on_the_whole_90_lattice():
    x = lattice(NP, 1.0)
    T_conv = plate_steady(x[:, 0], x[:, 1])
    near = x[:, 1] > 0.95  # within 0.05 of the heated side: the slow part of the series
    # near the heated side: 40,001 terms, row by row (tail below 1e-290 degC at d >= dx/2)
    assert direct_tail_bound(0.5 * DX, 40_001) < 1e-290
    T_long = np.concatenate([plate_steady(x[near][k:k + NP, 0], x[near][k:k + NP, 1], n_terms=40_001)
                             for k in range(0, int(near.sum()), NP)])
    np.testing.assert_allclose(T_conv[near], T_long, rtol=0, atol=1e-9)  # rounding, as above
    # further away 2,001 terms are converged (tail below 1e-120 degC at d >= 0.05 - dx/2)
    assert direct_tail_bound(0.05 - 0.5 * DX, 2001) < 1e-120
    np.testing.assert_allclose(T_conv[~near], plate_steady(x[~near, 0], x[~near, 1], n_terms=2001),
                               rtol=0, atol=1e-10)


def test_converged_series_for_every_side():
    # The four sides are rotations of one series; all four hot, the exact answer is 100 everywhere,
    # also next to the sides and corners where the 90-term series is degrees off.
    x = lattice(NP, 1.0)
    T = plate_steady(x[:, 0], x[:, 1], T_top=100.0, T_bottom=100.0, T_left=100.0, T_right=100.0)
    np.testing.assert_allclose(T, 100.0, rtol=0, atol=1e-9)  # rounding only
    T90 = plate_steady(x[:, 0], x[:, 1], T_top=100.0, T_bottom=100.0, T_left=100.0, T_right=100.0, n_terms=90)
    assert np.abs(T90 - 100.0).max() > 1.0


def test_plate_metrics_use_the_converged_reference(tmp_path):
    # A plate at np = 40 to steady state (the 90-term series is off by 0.29 degC there, enough to
    # tell the references apart; np = 90 costs minutes). dt = "auto" (the explicit-Euler limit)
    # instead of the paper's 1e-5 s keeps the run short: the steady state of the discrete system
    # does not depend on dt, only the step at which max |dT/dt| < steady.tol does.
    n = 40
    case = sphlab.load_case("plate", overrides={"geometry.np": n, "time.dt": "auto", "output.plots": False,
                                                "output.vtk": False, "output.every": 10.0})
    result = sphlab.run(case, out=tmp_path / "run")
    m = result.metrics
    assert m["t_steady"] is not None and m["reference_terms"] == "converged"
    _, p = read_particles(list_snapshots(result.run_dir)[-1])
    real = p.kind == FLUID
    x, T = p.x[real], p.T[real]
    err_conv = np.abs(T - plate_steady(x[:, 0], x[:, 1]))
    err_90 = np.abs(T - plate_steady(x[:, 0], x[:, 1], n_terms=90))
    # the metric is the error against the converged series (same arithmetic: float rounding only)
    assert m["max_abs_error"] == pytest.approx(err_conv.max(), abs=1e-9)
    # and not the error against the 90 terms, which differs by more than 0.1 degC at this np
    assert abs(err_90.max() - err_conv.max()) > 0.1
    np.testing.assert_allclose(PlateCase.reference_field(case.params, x, result.summary["t_end"], True),
                               plate_steady(x[:, 0], x[:, 1]), rtol=0, atol=0)
    # reference.n_terms = 90 still gives the paper's series, where a figure needs it
    params90 = dict(case.params, **{"reference.n_terms": 90})
    np.testing.assert_allclose(PlateCase.reference_field(params90, x, 0.0, True),
                               plate_steady(x[:, 0], x[:, 1], n_terms=90), rtol=0, atol=0)
