"""The weakly compressible SPH scheme (paper Table 2) as the simulation drives it: set-up,
compiled calls, checkpoints, the fields of snapshots and the hints of a divergence.

The compiled loops live beside it: :mod:`.sort` (the counting sort), :mod:`.pairs` (the pair
lists), :mod:`.passes` (the rate evaluation), :mod:`.stepper` (the stepping loop); the
dimension (2 or 3) is that of the particles' positions, a compile-time constant of those loops.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from ..._jit import ThreadChooser, call_with_literals, threads_for
from ...kernels import Kernel
from ...neighbours import CellGrid
from ...particles import WALL, Particles
from ...physics.eos import pressure_from_modified
from ...physics.models import FluidModel
from ..base import Scheme
from .params import SPARE_CELLS, FluidParams, GridShape, Span, terms_of
from .state import ParticleArrays, SortedState, Work, sorted_state, work_arrays
from .stepper import advance_fluid, evaluate_once

LITERALS = (2, 3, 4)  # kernel, terms and dim: compile-time constants of the compiled calls


@dataclass
class WeaklyCompressible(Scheme):
    """Weakly compressible SPH scheme (paper Table 2)."""

    kernel: Kernel
    model: FluidModel
    domain: tuple  # (lower, upper) box of the cell grid (m)
    search: str = "grid"
    planes: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    v_expected: float = 0.0  # flow speed scale for the set-up CFL estimate (m/s)
    hydrostatic_offset: tuple | None = None  # (rho0 |g|, H): modified pressure -> p = P + rho0 g (H - height)
    density_band: tuple | None = None  # divergence when a fluid density leaves it (kg/m^3)

    name = "weakly_compressible"
    finished = False

    def __post_init__(self) -> None:
        """The run-time state, made by :meth:`prepare` (once the particles are known) and
        :meth:`set_dt`; the model in its compiled form."""
        self.params = FluidParams.of(self.model)
        self.grid: CellGrid | None = None
        self.grid_shape: GridShape | None = None  # its geometry, as the compiled calls take it
        self._own: ParticleArrays | None = None  # the arrays of the latest call (own_arrays)
        self.terms = 0  # the optional terms compiled in (terms_of)
        self.state: SortedState | None = None  # the particles in cell order ...
        self.state2: SortedState | None = None  # ... and the buffer they are sorted into
        self.work: Work | None = None
        self.drho: np.ndarray | None = None  # the rates of the latest evaluation, in the particles' order
        self.acc: np.ndarray | None = None
        self.de: np.ndarray | None = None
        self.div_r: np.ndarray | None = None
        self.x_build: np.ndarray | None = None  # positions at the pair lists' latest build
        self.pairs: np.ndarray | None = None  # the pair lists (build_pairs)
        self.list_builds = 0  # builds of the pair lists by this scheme's calls
        self._grid_skin = self.params.skin  # the skin the cells were sized for (prepare)
        self.rates_ready = False
        self.threads: ThreadChooser | None = None
        self.dt_min = np.inf
        self.dt_last: float | None = None
        self.n_steps_total = 0
        self.dt_fixed = 0.0  # 0: the CFL step

    def prepare(self, particles: Particles) -> None:
        n = particles.n
        # the compiled calls sort into self.work, touching only the cells near the fluid (sort_by_cell):
        # a grid of up to a million cells beyond 16 per particle costs memory (12 MB), not time
        prm = self.params
        if not math.isclose(prm.support_radius, self.kernel.radius(prm.h), rel_tol=1e-12):
            # (the pair lists reach beyond the support: the kernel must be zero there)
            raise ValueError(f"smoothing.support_radius = {prm.support_radius!r} m; expected the kernel's support "
                             f"radius {self.kernel.radius(prm.h)!r} m for h = {prm.h!r} m")
        # cells as wide as half the pair lists' radius: a block of cells holds every pair of a list
        # at its build, and every pair within the support while the lists serve (moved_past_skin)
        self._grid_skin = prm.skin
        radius = prm.support_radius * (1.0 + prm.skin)
        self.grid = CellGrid.for_box(self.domain[0], self.domain[1], radius, n, self.search, bins=False,
                                     spare_cells=SPARE_CELLS)
        self.grid_shape = GridShape(self.grid.origin, self.grid.cell_size, self.grid.nx, self.grid.ny, self.grid.nz)
        self.terms = terms_of(self.params, bool(np.any(particles.kind == WALL)))
        self.state = sorted_state(n, particles.dim)
        self.state2 = sorted_state(n, particles.dim)
        self.work = work_arrays(n, self.grid.nx * self.grid.ny * self.grid.nz, particles.dim)
        # the rates of the latest evaluation, in the particles' order (the predictor-corrector's
        # next step starts from them: they are part of the state, see state_arrays)
        self.drho = np.zeros(n)
        self.acc = np.zeros((n, particles.dim))
        self.de = np.zeros(n)
        self.div_r = np.zeros(n)
        # where the pair lists were last built (in the particles' order; part of the state, see
        # state_arrays), and room for the lists, made longer by the compiled calls as they need
        self.x_build = particles.x.copy()
        self.pairs = np.zeros(0, np.uint32 if n < 2**32 else np.uint64)
        self.list_builds = 0
        self.rates_ready = False
        self.threads = ThreadChooser(n)
        self.dt_min = np.inf
        self.dt_last = None
        self.n_steps_total = 0

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Arrays beyond the particles that a resume needs, by name: the latest rates, and the
        positions at the pair lists' latest build (the resumed run builds the same lists from them,
        in the same order, and sums the same pairs in the same order as the run it continues)."""
        return {"acc": self.acc, "drho": self.drho, "de": self.de, "x_build": self.x_build}

    def checkpoint_state(self) -> dict:
        """The run-time numbers a resume needs: whether the latest rates are there, the steps."""
        return {"terms": self.terms, "rates_ready": self.rates_ready, "dt_min": self.dt_min, "dt_last": self.dt_last,
                "n_steps_total": self.n_steps_total, "dt_fixed": self.dt_fixed}

    def restore_state(self, state: dict) -> None:
        self.terms = int(state["terms"])
        self.rates_ready = bool(state["rates_ready"])
        self.dt_min = float(state["dt_min"])
        self.dt_last = None if state["dt_last"] is None else float(state["dt_last"])
        self.n_steps_total = int(state["n_steps_total"])
        self.dt_fixed = float(state["dt_fixed"])

    def restore_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        own = self.state_arrays()
        for name, arr in arrays.items():
            own[name][...] = arr

    def stable_dt(self) -> float:
        """Set-up estimate of the CFL limit (acoustic with v_expected, viscous, force from |g|)."""
        prm = self.params
        dt = prm.cfl * prm.h / (prm.c0 + self.v_expected)
        g = float(np.hypot(np.hypot(prm.gx, prm.gy), prm.gz))
        if g > 0:
            dt = min(dt, 0.25 * np.sqrt(prm.h / g))
        if prm.mu > 0:
            dt = min(dt, 0.125 * prm.h ** 2 * prm.rho0 / prm.mu)
        return float(dt)

    def set_dt(self, dt: float | None) -> None:
        self.dt_fixed = 0.0 if dt is None else float(dt)

    def dt_used(self):
        if self.dt_fixed > 0:
            return self.dt_fixed
        return {"min": float(self.dt_min), "last": self.dt_last}

    def own_arrays(self, particles: Particles) -> ParticleArrays:
        """The particles' arrays and the scheme's latest rates, for the compiled calls (the same
        tuple call after call while the arrays are the same: the call then skips Numba's typing)."""
        p = particles
        arrays = (p.x, p.v, p.rho, p.p, p.m, p.e, p.kind, p.free_surface, self.acc, self.drho, self.de, self.div_r)
        if self._own is None or any(a is not b for a, b in zip(self._own, arrays)):
            self._own = ParticleArrays(*arrays)
        return self._own

    def _check_skin(self) -> None:
        """The cells were sized for the pair lists' skin at :meth:`prepare`: a wider skin since
        would need wider cells."""
        if self.params.skin != self._grid_skin:
            raise RuntimeError(f"the pair lists' skin is {self.params.skin!r}, the cells were made for "
                               f"{self._grid_skin!r}: call prepare() after changing it")

    def advance(self, particles: Particles, t: float, t_stop: float, max_steps: int, t_reach: float = math.inf):
        self._check_skin()
        threads = self.threads.pick()
        numba.set_num_threads(threads)
        tick = time.perf_counter()
        steps, t_new, dt_last, dt_min, self.pairs, builds, swapped = call_with_literals(
            advance_fluid, LITERALS, self.own_arrays(particles), self.grid_shape, self.kernel.code, self.terms,
            particles.dim, self.params, self.state, self.state2, self.work, self.planes,
            Span(t, t_stop, max_steps, self.dt_fixed, self.rates_ready, False, t_reach), self.x_build, self.pairs)
        self.list_builds += int(builds)
        if swapped:  # the call's sorted state ended in the other buffer: the next call continues from it
            self.state, self.state2 = self.state2, self.state
        if self.threads.calls > 1:  # the first call loads (or compiles) the kernels
            self.threads.record(threads, time.perf_counter() - tick, steps)
        if steps:
            self.rates_ready = True
            self.dt_last = float(dt_last)
            self.dt_min = min(self.dt_min, float(dt_min))
        return steps, t_new

    def evaluate(self, particles: Particles, *, moments_only: bool = False) -> dict[str, np.ndarray]:
        """One rate evaluation at the particles' state (their p and rho are updated as the
        evaluation sets them); the rates and the fluid sums in the particles' order. With
        ``moments_only``, only the fluid sums (div r, Shepard, CSPM), nothing is changed."""
        n = particles.n
        out = {"drho": np.zeros(n), "acc": np.zeros((n, particles.dim)), "de": np.zeros(n),
               "shepard": np.zeros(n), "rho_cspm": np.zeros(n), "cspm_inv": np.zeros((n, particles.dim ** 2)),
               "div_r": np.zeros(n)}
        rho, p, fs = (particles.rho.copy(), particles.p.copy(), particles.free_surface.copy()) if moments_only \
            else (particles.rho, particles.p, particles.free_surface)
        own = ParticleArrays(particles.x, particles.v, rho, p, particles.m, particles.e, particles.kind, fs,
                             out["acc"], out["drho"], out["de"], out["div_r"])
        self._check_skin()
        numba.set_num_threads(threads_for(n))
        self.pairs = call_with_literals(
            evaluate_once, LITERALS, own, self.grid_shape, self.kernel.code, self.terms, particles.dim, self.params,
            self.state, self.work, self.planes, out["shepard"], out["rho_cspm"], out["cspm_inv"], moments_only,
            self.pairs)
        return out

    def physical_pressure(self, particles: Particles) -> np.ndarray:
        """The pressure p: for the modified form P + rho0 g (H - y) (paper eq. 15; y the last,
        vertical axis), else p."""
        if self.hydrostatic_offset is None:
            return particles.p
        rho0_g, height = self.hydrostatic_offset
        return pressure_from_modified(particles.p, rho0_g, height, particles.x[:, -1])

    def detect_free_surface(self, particles: Particles) -> None:
        """Free-surface flags and div r of the current state (div r below the threshold, Lee et
        al. 2008), nothing else changed: a call of the time loop's compiled code that takes no
        step (:class:`Span` ``moments_only``). That code is loaded for the run anyway: one kernel
        fewer to load than with :func:`evaluate_once`, and no result arrays made per snapshot."""
        self._check_skin()
        numba.set_num_threads(threads_for(particles.n))
        call_with_literals(
            advance_fluid, LITERALS, self.own_arrays(particles), self.grid_shape, self.kernel.code, self.terms,
            particles.dim, self.params, self.state, self.state2, self.work, self.planes,
            Span(0.0, 0.0, 0, self.dt_fixed, self.rates_ready, True, math.inf), self.x_build, self.pairs)

    def extra_fields(self, particles: Particles) -> dict:
        if not self.params.fluid_pass:
            self.detect_free_surface(particles)
        out = {"speed": np.hypot.reduce(particles.v, axis=1), "div_r": self.div_r.copy()}
        if self.hydrostatic_offset is not None:
            out["p_total"] = self.physical_pressure(particles)
        return out

    def divergence_hint(self) -> str:
        prm = self.params
        limit = self.stable_dt()
        parts = []
        if self.dt_fixed > limit:
            parts.append(f"time.dt = {self.dt_fixed:g} s is above the CFL limit {limit:.3g} s (use \"auto\")")
        if self.v_expected > 0 and prm.c0 < 10 * self.v_expected:
            parts.append(f"c0 = {prm.c0:.3g} m/s is below 10 times the expected flow speed {self.v_expected:.3g} m/s")
        if prm.alpha == 0 and prm.delta == 0:
            parts.append("no artificial viscosity and no density diffusion damp the acoustic noise")
        if prm.integrator == 0:
            parts.append("forward Euler amplifies the acoustic mode (try time.integrator = \"symplectic\")")
        return ("Likely cause: " + "; ".join(parts) + ".") if parts else \
            "Likely cause: h/dx too small or a time step near the stability limit; try a smaller time.dt."
