"""Throughput of one full fluid step on a dam-break-like block, against the number of particles.

The block is the dam-break case scaled by its particle spacing: a square water column of side
a = 0.114 m with n x n particles (dx = a / n), in a tank twice as long, with three layers of
dummy wall particles (the default "modern" preset: Tait EOS, continuity with density diffusion,
momentum with Monaghan artificial viscosity and laminar viscosity, Adami wall pressure, gravity,
pair lists with a skin, built again with a counting sort by cell when a particle has moved half
the skin). n is chosen so that fluid plus wall particles come close to the requested N.

The block starts at rest, so that within the measured steps its pair lists are built again
seldom (the note says how often). The default dam break builds them about every 8 steps over its
whole run; the row "lists built every step" (skin 0) is the bound for a flow that would need new
lists at each step.

Each measurement starts from the initial state, with a fixed time step (the case's CFL
estimate), after one warm-up call that loads the compiled kernels, and times
``scheme.advance(particles, t, t_stop, max_steps)`` over a fixed number of steps.

* ``predictor_corrector`` (the fluid cases' default) and ``symplectic_euler`` evaluate the rates
  once per step;
* ``symplectic`` (position Verlet) evaluates them twice per step.

Pair interactions: the ordered pairs (a, b), a != b, within the kernel support, counted once on
the initial positions with :func:`sphlab.neighbours.neighbour_lists` (every pair appears once
from each side, as the gather loops visit it), times the rate evaluations per step.

In 3D (``--dims 3``) the block is the 3D still-water tank (``sphlab run tank --set
geometry.dim=3``): a cube of n x n x n fluid particles in a square basin, dummy walls below and on
its four sides (three layers), the same scheme and settings; n is chosen so that fluid plus wall
particles come closest to N. A 3D particle (the quintic spline at h = dx, the 3D tank's kernel) has
about five times the neighbours of a 2D one (103 pairs per particle in the support against 20
at 1e5), so the figure to compare between the two is the pair interactions per second.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from sphlab.integrators import EVALUATIONS_PER_STEP as EVALUATIONS

from .common import log, make_row

COLUMN = 0.114  # m, the paper's column width
DEFAULT_SIZES = (1_000, 10_000, 100_000, 1_000_000)
DEFAULT_INTEGRATORS = ("predictor_corrector", "symplectic")


def block_case(n: int, integrator: str = "predictor_corrector", dim: int = 2):
    """The dam-break case with n x n fluid particles in a square column (a = 0.114 m); in 3D
    the tank with n x n x n fluid particles in its square basin."""
    import sphlab
    if dim == 3:
        return sphlab.load_case("tank", overrides={
            "geometry.dim": 3, "geometry.np": n, "time.integrator": integrator,
            "output.plots": False, "output.vtk": False})
    return sphlab.load_case("dambreak", overrides={
        "geometry.dx": COLUMN / n, "geometry.column_width": COLUMN, "geometry.column_height": COLUMN,
        "geometry.tank_length": 2.0 * COLUMN, "time.integrator": integrator,
        "output.plots": False, "output.vtk": False})


def side_for(n_target: int, dim: int = 2) -> int:
    """Particles across the column (the basin in 3D) so that fluid + walls come closest to
    ``n_target``."""
    totals: dict[int, int] = {}

    def total(n):
        if n not in totals:
            totals[n] = block_case(n, dim=dim).particles.n
        return totals[n]
    if dim == 3:  # walls grow as n^2: start from the cube root and walk down to the closest
        n = max(4, round(n_target ** (1.0 / 3.0)))
        while n > 4 and total(n - 1) >= n_target:
            n -= 1
        return n if n == 4 or abs(total(n) - n_target) <= abs(total(n - 1) - n_target) else n - 1
    # wall particles grow linearly with n: fit w(n) = w1 n + w0 on two small blocks
    n1, n2 = 20, 40
    w1 = ((total(n2) - n2 * n2) - (total(n1) - n1 * n1)) / (n2 - n1)
    w0 = (total(n1) - n1 * n1) - w1 * n1
    n = (-w1 + math.sqrt(w1 * w1 - 4.0 * (w0 - n_target))) / 2.0
    return max(4, int(round(n)))


def size_label(n: int) -> str:
    """1000 -> '1e3', 15000 -> '15000'."""
    return f"{n:g}".replace("e+0", "e").replace("e+", "e")


def steps_for(n_particles: int) -> int:
    """About 1e7 particle-steps per measurement, between 100 and 5000 steps. Each measurement is
    one compiled call, which starts by sorting the particles and building their pair lists (as
    every call of a run does): at least 100 steps share that build at every size, so that 1e5
    and 1e6 particles compare per particle on the same terms (with 10 steps at 1e6, the build
    was a tenth of each step's time)."""
    return int(min(5000, max(100, round(1e7 / n_particles))))


def count_pairs(case) -> int:
    from sphlab.neighbours import neighbour_lists
    radius = case.scheme.kernel.radius(case.scheme.params.h)
    start, _ = neighbour_lists(case.particles.x, radius, "grid")
    return int(start[-1])


def time_steps(case, steps: int, repeat: int, skin: float | None = None) -> tuple[list[float], float, bool, int]:
    """Seconds per step, ``repeat`` times, each from the initial state, with the pair lists' skin
    ``skin`` (None: the default); (samples, dt, finite, builds of the pair lists per run)."""
    scheme = case.scheme
    if skin is not None:
        scheme.params = scheme.params._replace(skin=skin)
    base = case.particles.copy()
    dt = float(scheme.stable_dt())
    p = base.copy()
    scheme.prepare(p)
    scheme.set_dt(dt)
    scheme.advance(p, 0.0, 1e9, 2)  # warm-up: load the compiled kernels
    samples, finite = [], True
    for _ in range(repeat):
        p = base.copy()
        scheme.prepare(p)
        scheme.set_dt(dt)
        t0 = time.perf_counter()
        done, _ = scheme.advance(p, 0.0, 1e9, steps)
        elapsed = time.perf_counter() - t0
        samples.append(elapsed / max(int(done), 1))
        finite &= bool(np.all(np.isfinite(p.rho)) and np.all(np.isfinite(p.x)))
    return samples, dt, finite, scheme.list_builds


def run(args) -> list[dict[str, Any]]:
    import numba
    rows = []
    threads = numba.get_num_threads()
    for dim in args.dims:
        rows += run_dim(args, dim, threads)
    return rows


def run_dim(args, dim: int, threads: int) -> list[dict[str, Any]]:
    rows = []
    for n_target in args.sizes:
        side = side_for(n_target, dim)
        for integrator in args.integrators:
            case = block_case(side, integrator, dim)
            n = case.particles.n
            counts = case.particles.counts()
            steps = args.steps or steps_for(n)
            pairs = count_pairs(case)
            evals = EVALUATIONS[integrator]
            log(f"step: {dim}D {integrator}, {' x '.join([str(side)] * dim)} fluid + {n - counts['fluid']} wall = "
                f"{n} particles, {steps} steps x {args.repeat}")
            samples, dt, finite, builds = time_steps(case, steps, args.repeat)
            bench = f"{integrator} N~{size_label(n_target)}" + (" 3D" if dim == 3 else "")
            role = ("one step = one rate evaluation" if evals == 1 else f"{evals} rate evaluations per step") + (
                " (the fluid cases' default)" if integrator == "predictor_corrector" else "")
            note = (f"{counts['fluid']} fluid, {n - counts['fluid']} wall; {steps} steps at dt = {dt:.3g} s; "
                    f"{role}; pair lists built: {builds} (the first at the start); {threads} threads"
                    + ("" if finite else "; NON-FINITE STATE"))
            rows.append(make_row("step", bench, "time per step", "ms", [s * 1e3 for s in samples],
                                 particles=n, note=note))
            if integrator == "predictor_corrector":
                every, _, finite_every, _ = time_steps(block_case(side, integrator, dim), steps, args.repeat, skin=0.0)
                rows.append(make_row("step", bench, "time per step, lists built every step", "ms",
                                     [s * 1e3 for s in every], particles=n,
                                     note="skin 0" + ("" if finite_every else "; NON-FINITE STATE")))
            rows.append(make_row("step", bench, "particle-steps per second", "M/s",
                                 [n / s / 1e6 for s in samples], particles=n))
            rows.append(make_row("step", bench, "pair interactions per second", "M/s",
                                 [pairs * evals / s / 1e6 for s in samples], particles=n,
                                 note=f"{pairs} ordered pairs in the support ({pairs / n:.1f} per particle)"))
    return rows
