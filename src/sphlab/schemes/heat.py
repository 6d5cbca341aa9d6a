"""The heat-conduction scheme: static particles, the SPH Laplacian of the paper's eq. (12),
Dirichlet walls held by virtual particles, explicit Euler.

The scheme owns its compiled loops and advances the temperatures by many time steps per call (no
Python inside the time loop). The kernel is passed to the compiled loops as a compiled function,
flags and constants as plain numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import literally

from .._jit import call_with_literals, jit, prange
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
def conduction_rates(T, neighbours, weights, rate):
    """dT_a/dt = sum_b k_ab (T_a - T_b) for the real particles a (paper eq. 12), gather form.

    Row a of ``neighbours``/``weights`` lists a's neighbours and k_ab, padded to the table's width
    with a itself and k = 0 (terms of +0.0: the sum and its bits are those of the neighbours
    alone). A fixed trip count makes the loop 1.6x faster than over a's run of a flat list (its
    end unpredictable to the processor), measured at np = 90."""
    width = neighbours.shape[1]
    for a in prange(neighbours.shape[0]):
        s = 0.0
        t_a = T[a]
        for k in range(width):
            s += weights[a, k] * (t_a - T[neighbours[a, k]])  # eq. (12)
        rate[a] = s


def padded_tables(start: np.ndarray, index: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The neighbour lists ``index[start[a]:start[a + 1]]`` and their weights as two tables of
    one row per particle, as wide as the longest list; the rest of a row is a itself with weight 0."""
    n = len(start) - 1
    counts = np.diff(start)
    width = max(int(counts.max()) if n else 0, 1)
    rows = np.repeat(np.arange(n), counts)
    cols = np.arange(len(index)) - np.repeat(start[:-1], counts)
    neighbours = np.repeat(np.arange(n, dtype=np.int64)[:, None], width, axis=1)
    weights = np.zeros((n, width))
    neighbours[rows, cols] = index
    weights[rows, cols] = weight
    return neighbours, weights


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
def advance_heat(T, rate, neighbours, weights, ghost, image, offset, scale,
                 t0, dt, t_stop, max_steps, steady_tol):
    """Advance up to ``max_steps`` Euler steps, to ``t_stop`` or to steady state.

    Returns (steps taken, time reached, max |dT/dt| at the last rate evaluation, steady flag).
    Steady state: max over real particles of |dT/dt| below ``steady_tol`` (checked before a step).
    """
    steps = 0
    t = t0
    max_rate = np.inf
    while steps < max_steps and t_stop - t > 1e-9 * dt:
        step = min(dt, t_stop - t)
        update_ghost_temperatures(T, ghost, image, offset, scale)
        conduction_rates(T, neighbours, weights, rate)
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
    neighbour_table: np.ndarray = field(default=None, repr=False)  # (real, width): conduction_rates
    weight_table: np.ndarray = field(default=None, repr=False)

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
        self.neighbour_table, self.weight_table = padded_tables(self.start, self.index, self.weight)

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

    def advance(self, particles: Particles, t: float, t_stop: float, max_steps: int):
        steps, t_new, max_rate, steady = advance_heat(
            particles.T, self.rate, self.neighbour_table, self.weight_table,
            self.ghost, self.ghost_image, self.ghost_offset, self.ghost_scale,
            t, self.dt, t_stop, max_steps, self.steady_tol)
        self.max_rate = float(max_rate)
        if steady:
            self.finished = True
            self.t_steady = float(t_new)
        return steps, t_new
