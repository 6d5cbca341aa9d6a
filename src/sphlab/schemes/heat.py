"""The heat-conduction scheme: static particles, the SPH Laplacian of the paper's eq. (12),
Dirichlet walls held by virtual particles, explicit Euler.

The scheme owns its compiled loops and advances the temperatures by many time steps per call (no
Python inside the time loop). The kernel is passed to the compiled loops as a compiled function,
flags and constants as plain numbers.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np
from numba import literally

from .._jit import ThreadChooser, call_with_literals, jit, prange
from ..kernels import Kernel, kernel_dwdr
from ..neighbours import neighbour_lists
from ..particles import FLUID, Particles
from ..physics.energy import conduction_weight
from .base import Scheme


@jit()
def _conduction_weights(x, volume, h, diffusivity, kernel, start, index, weight):
    """k_ab of eq. (12) for every listed pair (static particles: computed once). ``kernel``: the
    kernel's code, a compile-time constant (a kernel function passed as an argument would put a
    dispatcher type into Numba's cache index, which fails to save once several processes have
    compiled it: "underlying object has vanished")."""
    literally(kernel)
    for a in range(start.shape[0] - 1):
        for k in range(start[a], start[a + 1]):
            b = index[k]
            r0 = x[a, 0] - x[b, 0]
            r1 = x[a, 1] - x[b, 1]
            r2 = r0 * r0 + r1 * r1
            r = np.sqrt(r2)
            # r_ab . grad_w_ab = r dW/dr
            weight[k] = conduction_weight(volume[b], r * kernel_dwdr(kernel, r, h), r2, h, diffusivity)


@jit(parallel=True)
def conduction_rates(T, runs, run_offsets, run_weights, rows, neighbours, weights, rate):
    """dT_a/dt = sum_b k_ab (T_a - T_b) for the real particles a (paper eq. 12), gather form,
    each sum over a's neighbours b in ascending order.

    The tables are :class:`ConductionTables` (built by :func:`conduction_tables`). Run ``r``
    holds the particles ``runs[r, 0] <= a < runs[r, 1]`` whose neighbours sit at the same index
    offsets ``b - a = run_offsets[r, k]`` with the same weights ``run_weights[r, k]``,
    ``k < runs[r, 2]`` (the inside of a lattice stored row by row, where k_ab depends on the
    offset alone): their sums are taken for the whole run at once, one offset after the other,
    reading ``T`` contiguously (vectorised, unlike a gather of one row after the other). The other
    particles (``rows``: near the walls) are gathered through the padded tables
    ``neighbours``/``weights``: row i lists particle rows[i]'s neighbours and k_ab, padded to the
    table's width with a itself and k = 0 (terms of +0.0: the sum and its bits are those of the
    neighbours alone)."""
    for r in prange(runs.shape[0]):
        a0 = runs[r, 0]
        a1 = runs[r, 1]
        # slices indexed from 0: no negative-index wrap-around test per element, so the loops
        # vectorise (indexing T[a + off] directly does not)
        rate_a = rate[a0:a1]
        t_a = T[a0:a1]
        for i in range(a1 - a0):
            rate_a[i] = 0.0
        for k in range(runs[r, 2]):
            off = run_offsets[r, k]
            t_b = T[a0 + off:a1 + off]
            k_ab = run_weights[r, k]
            for i in range(a1 - a0):
                rate_a[i] += k_ab * (t_a[i] - t_b[i])  # eq. (12)
    width = neighbours.shape[1]
    for i in prange(rows.shape[0]):
        a = rows[i]
        s = 0.0
        t_a = T[a]
        for k in range(width):
            s += weights[i, k] * (t_a - T[neighbours[i, k]])  # eq. (12)
        rate[a] = s


MIN_RUN = 8
"""Shortest run of particles with the same neighbour offsets summed as a run (shorter ones are
gathered row by row; a run's set-up costs about what a few rows do)."""
HEAT_SERIAL_BELOW = 20_000
"""Real particles below which the heat loops run on one thread: a step is three short parallel
loops, and on a plate of the paper's sizes a second thread costs more than it saves (the times:
docs/time_stepping.md). Above it the run's calls are timed with both counts
(:class:`~sphlab._jit.ThreadChooser`)."""
RUN_WEIGHT_RTOL = 1e-12
"""How far a run particle's own k_ab may lie from the run's (its first particle's), relative to
the largest |k_ab|, for the run to be summed with one weight per offset. On a lattice the weights
of one offset differ only by the round-off of the positions (up to 5e-14 on the plate); a run
whose weights differ by more is gathered row by row."""


@dataclass
class ConductionTables:
    """The neighbour lists and weights of eq. (12) laid out for :func:`conduction_rates`."""

    runs: np.ndarray  # (n_runs, 3): first particle, end, number of neighbours
    run_offsets: np.ndarray  # (n_runs, width): neighbour index offsets b - a, ascending
    run_weights: np.ndarray  # (n_runs, width): the k_ab of the offsets
    rows: np.ndarray  # the other particles
    neighbours: np.ndarray  # (len(rows), width): their neighbours, padded with a itself
    weights: np.ndarray  # (len(rows), width): their k_ab, padded with 0

    def arrays(self) -> tuple:
        """The tables in :func:`conduction_rates`' argument order."""
        return (self.runs, self.run_offsets, self.run_weights, self.rows, self.neighbours, self.weights)


def conduction_tables(start: np.ndarray, index: np.ndarray, weight: np.ndarray,
                      min_run: int = MIN_RUN) -> ConductionTables:
    """Lay out the CSR lists ``index[start[a]:start[a + 1]]`` (ascending) and their weights for
    :func:`conduction_rates`: runs of at least ``min_run`` consecutive particles with the same
    neighbour offsets and weights (within :data:`RUN_WEIGHT_RTOL`), and the rest as padded rows."""
    n = len(start) - 1
    counts = np.diff(start)
    width = max(int(counts.max()) if n else 0, 1)
    rows_of = np.repeat(np.arange(n), counts)
    cols = np.arange(len(index)) - np.repeat(start[:-1], counts)
    offsets = np.zeros((n, width), dtype=np.int64)
    offsets[rows_of, cols] = index - rows_of
    table_w = np.zeros((n, width))
    table_w[rows_of, cols] = weight
    # a particle continues its predecessor's run when its count and offsets are the same
    same = np.zeros(n, dtype=bool)
    if n > 1:
        same[1:] = (counts[1:] == counts[:-1]) & np.all(offsets[1:] == offsets[:-1], axis=1)
    first = np.flatnonzero(~same)
    ends = np.append(first[1:], n)
    long = (ends - first) >= min_run
    scale = float(np.max(np.abs(weight))) if len(weight) else 0.0
    for r in np.flatnonzero(long):  # one weight per offset: the run's first particle's
        w = table_w[first[r]:ends[r]]
        long[r] = bool(np.all(np.abs(w - w[0]) <= RUN_WEIGHT_RTOL * scale))
    runs = np.column_stack([first[long], ends[long], counts[first[long]]]).astype(np.int64)
    in_run = np.zeros(n, dtype=bool)
    for a0, a1, _ in runs:
        in_run[a0:a1] = True
    rows = np.flatnonzero(~in_run).astype(np.int64)
    neighbours = offsets[rows] + rows[:, None]
    pad = np.arange(width)[None, :] >= counts[rows][:, None]
    neighbours[pad] = np.broadcast_to(rows[:, None], neighbours.shape)[pad]
    return ConductionTables(runs=runs.reshape(-1, 3), run_offsets=np.ascontiguousarray(offsets[runs[:, 0]]),
                            run_weights=np.ascontiguousarray(table_w[runs[:, 0]]), rows=rows,
                            neighbours=np.ascontiguousarray(neighbours), weights=table_w[rows].copy())


@jit(parallel=True)
def _euler_update(T, rate, dt):
    """Explicit Euler: T^{n+1} = T^n + dt dT/dt (paper section 3.4)."""
    for a in prange(rate.shape[0]):
        T[a] += dt * rate[a]


@jit()
def update_ghost_temperatures(T, ghost, image, offset, scale):
    """Virtual particle temperatures T_g = offset_g + scale_g T[image_g].

    A fixed wall temperature has scale 0; a mirrored ghost has T_g = 2 T_wall - T_image
    (offset 2 T_wall, scale -1), which keeps the Dirichlet wall on the wall line.
    """
    for k in range(ghost.shape[0]):
        T[ghost[k]] = offset[k] + scale[k] * T[image[k]]


@jit()
def _max_abs(values):
    m = 0.0
    for v in values:
        m = max(m, abs(v))
    return m


@jit()
def advance_heat(T, rate, runs, run_offsets, run_weights, rows, neighbours, weights,
                 ghost, image, offset, scale, t0, dt, t_stop, max_steps, steady_tol, t_reach):
    """Advance up to ``max_steps`` Euler steps, to ``t_stop`` (the last step cut to land on it), to
    the first step that reaches ``t_reach`` or to steady state.

    Returns (steps taken, time reached, max |dT/dt| at the last rate evaluation, steady flag).
    Steady state: max over real particles of |dT/dt| below ``steady_tol`` (checked before a step).
    """
    steps = 0
    t = t0
    max_rate = np.inf
    while steps < max_steps and t_stop - t > 1e-9 * dt and t_reach - t > 1e-9 * dt:
        step = min(dt, t_stop - t)
        update_ghost_temperatures(T, ghost, image, offset, scale)
        conduction_rates(T, runs, run_offsets, run_weights, rows, neighbours, weights, rate)
        max_rate = _max_abs(rate)
        if max_rate < steady_tol:
            return steps, t, max_rate, True
        _euler_update(T, rate, step)
        steps += 1
        t += step  # the same sequence of additions however the steps are split between calls
    update_ghost_temperatures(T, ghost, image, offset, scale)
    return steps, t, max_rate, False


@dataclass
class HeatConduction(Scheme):
    """Heat conduction in static particles (paper section 4.1).

    Real particles (kind FLUID) come first in the particle arrays; virtual particles hold the
    walls through ``ghost_image``/``ghost_offset``/``ghost_scale`` (see
    :func:`update_ghost_temperatures`).
    """

    kernel: Kernel
    h: float
    diffusivity: float
    ghost: np.ndarray
    ghost_image: np.ndarray
    ghost_offset: np.ndarray
    ghost_scale: np.ndarray
    search: str = "grid"
    steady_tol: float = 0.0
    start: np.ndarray = field(default=None, repr=False)
    index: np.ndarray = field(default=None, repr=False)
    weight: np.ndarray = field(default=None, repr=False)
    rate: np.ndarray = field(default=None, repr=False)
    tables: ConductionTables = field(default=None, repr=False)  # conduction_rates' layout

    name = "heat_conduction"

    def prepare(self, particles: Particles) -> None:
        """Neighbour lists and the weights of eq. (12), once (the particles never move)."""
        n_real = int(np.count_nonzero(particles.kind == FLUID))
        if not np.all(particles.kind[:n_real] == FLUID):
            raise ValueError("real particles must come first")
        start, index = neighbour_lists(particles.x, self.kernel.radius(self.h), self.search)
        self.start = start[: n_real + 1].copy()
        self.index = index[: self.start[-1]].copy()
        self.weight = np.zeros(len(self.index))
        volume = particles.m / particles.rho
        call_with_literals(_conduction_weights, (4,), particles.x, volume, self.h, self.diffusivity,
                           self.kernel.code, self.start, self.index, self.weight)
        self.rate = np.zeros(n_real)
        self.tables = conduction_tables(self.start, self.index, self.weight)
        self.threads = ThreadChooser(n_real, serial_below=HEAT_SERIAL_BELOW)

    def stable_dt(self) -> float:
        """Largest stable explicit-Euler step.

        The operator is L T_a = sum_b k_ab (T_a - T_b) with k_ab <= 0; by Gershgorin's theorem its
        eigenvalues lie in [-2 D, 0], D = max_a sum_b |k_ab|, so Euler is stable for dt <= 1/D.
        """
        diag = np.add.reduceat(np.abs(self.weight), self.start[:-1]) if len(self.weight) else np.zeros(1)
        return float(1.0 / np.max(diag))

    def mean_neighbours(self) -> float:
        return float(np.mean(np.diff(self.start)))

    # -- the scheme interface used by the simulation -------------------------------------------
    def __post_init__(self) -> None:
        self.dt = float("nan")  # set by set_dt
        self.finished = False  # set when steady state is reached
        self.t_steady: float | None = None
        self.max_rate = float("inf")  # the largest |dT/dt| of the latest call
        self.threads: ThreadChooser | None = None  # the calls' thread count (made by prepare)

    def checkpoint_state(self) -> dict:
        return {"dt": self.dt, "max_rate": self.max_rate, "finished": self.finished, "t_steady": self.t_steady}

    def restore_state(self, state: dict) -> None:
        self.dt = float(state["dt"])
        self.max_rate = float(state.get("max_rate", float("inf")))
        self.finished = bool(state.get("finished", False))
        self.t_steady = state.get("t_steady")

    def set_dt(self, dt: float | None) -> None:
        self.dt = self.stable_dt() if dt is None else dt

    def dt_used(self) -> float:
        return self.dt

    def divergence_hint(self) -> str:
        return f"Likely cause: time.dt above the stability limit {self.stable_dt():.3g} s; use time.dt = \"auto\"."

    def advance(self, particles: Particles, t: float, t_stop: float, max_steps: int, t_reach: float = math.inf):
        threads = self.threads.pick()
        numba.set_num_threads(threads)
        tick = time.perf_counter()
        steps, t_new, max_rate, steady = advance_heat(
            particles.T, self.rate, *self.tables.arrays(),
            self.ghost, self.ghost_image, self.ghost_offset, self.ghost_scale,
            t, self.dt, t_stop, max_steps, self.steady_tol, t_reach)
        if self.threads.calls > 1:  # the first call loads (or compiles) the loops
            self.threads.record(threads, time.perf_counter() - tick, steps)
        self.max_rate = float(max_rate)
        if steady:
            self.finished = True
            self.t_steady = float(t_new)
        return steps, t_new
