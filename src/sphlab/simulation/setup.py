"""Set-up checks, before any work and before the run folder is touched: the time step, settings
that can never finish or are known to give poor results, and the initial particles. Pure
functions of the case (bad input stops here, exit status 2)."""

from __future__ import annotations

import math

import numpy as np

from ..cases.base import Case
from ..config import CaseError
from ..particles import FLUID, Particles
from .guard import find_divergence

MAX_STEPS = 1e12  # more steps than this can never finish: bad input
LONG_RUN_STEPS = 1e8  # more than this: a warning
MAX_SNAPSHOTS = 100_000


def choose_time_step(case: Case, scheme) -> tuple[float, float, list[str]]:
    """Set the scheme's time step (``time.dt``: a number, or "auto" for its stable step); return
    (the stable step, the fixed step of the run or 0 for an adaptive one, warnings)."""
    found = []
    limit = scheme.stable_dt()
    if case.dt == "auto":
        scheme.set_dt(None)
    else:
        if case.dt > limit:
            found.append(f"time.dt = {case.dt:g} s exceeds the stability limit {limit:.3g} s; "
                         f"the run may diverge (use time.dt = \"auto\")")
        scheme.set_dt(float(case.dt))
    used = scheme.dt_used()
    dt_fixed = float(used) if isinstance(used, (int, float, np.floating)) and used > 0 else 0.0
    return limit, dt_fixed, found


def check_settings(case: Case, dt_limit: float, dt_fixed: float) -> list[str]:
    """Checks of the set-up before any work: CaseError for a run that can never finish,
    warnings (returned) for settings known to give poor or unstable results. ``dt_limit``: the
    scheme's stable step; ``dt_fixed``: the fixed step of the run (0: adaptive)."""
    info, params = case.info, case.params
    found = []
    if case.dt == "auto" and not (dt_limit > 0 and math.isfinite(dt_limit)):
        raise CaseError(f"the stable time step is {dt_limit:g} s: no particle has a neighbour within the "
                        f"kernel support (raise physics.support_dx) or the physics values are degenerate")
    dt = dt_fixed if dt_fixed > 0 else dt_limit
    if dt > 0 and math.isfinite(dt):
        n_steps = case.t_end / dt
        if n_steps > MAX_STEPS:
            raise CaseError(f"time.t_end = {case.t_end:g} s at a time step of {dt:.3g} s is {n_steps:.3g} steps, "
                            f"more than a run can take ({MAX_STEPS:.0e}); use a shorter time.t_end or a larger time.dt")
        if n_steps > LONG_RUN_STEPS:
            found.append(f"about {n_steps:.3g} time steps to time.t_end = {case.t_end:g} s: a very long run")
    output = case.output
    n_out = case.t_end / output.every
    if n_out > MAX_SNAPSHOTS:
        raise CaseError(f"output.every = {output.every:g} s writes {n_out:.3g} snapshots to time.t_end = "
                        f"{case.t_end:g} s; at most {MAX_SNAPSHOTS} (use a larger output.every)")
    every = output.checkpoint_every
    if isinstance(every, (int, float)) and every > 0 and case.t_end / every > MAX_SNAPSHOTS:
        raise CaseError(f"output.checkpoint_every = {every:g} s writes {case.t_end / every:.3g} checkpoints; "
                        f"at most {MAX_SNAPSHOTS} (use a larger output.checkpoint_every)")

    # resolution: h/dx and the number of particles in a kernel support (2D lattice)
    dx, h = info.get("dx"), info.get("h")
    h_dx = info.get("h_over_dx", h / dx if dx and h else None)
    radius = info.get("support_radius")
    if radius is None and h and info.get("kernel"):
        try:
            from ..kernels import get_kernel
            radius = get_kernel(info["kernel"]).radius(h)
        except (KeyError, ValueError, AttributeError):
            radius = None
    if dx and radius and h_dx:
        r_dx = radius / dx
        per_support = math.pi * r_dx * r_dx
        what = (f"h/dx = {h_dx:.3g} with the {info.get('kernel', '?')} kernel: support {r_dx:.3g} dx, "
                f"about {per_support:.0f} particles per support")
        if r_dx < 2.0:
            found.append(f"{what}; fewer than ~12 makes the SPH sums inaccurate (raise physics.support_dx)")
        elif r_dx > 4.5:
            found.append(f"{what}; more than ~60 is slow and over-smooths (lower physics.support_dx)")

    # weak compressibility: c0 against 10 sqrt(g H) and the expected Mach number
    c0, g = info.get("c0"), params.get("physics.gravity")
    height = info.get("H", info.get("column_height", params.get("geometry.depth")))
    if c0 and g and height and g > 0 and height > 0:
        c_ref = 10.0 * math.sqrt(g * height)
        if c0 < 0.99 * c_ref:
            found.append(f"c0 = {c0:.3g} m/s is below 10 sqrt(g H) = {c_ref:.3g} m/s (H = {height:.3g} m): "
                         f"density errors above ~1 %; raise physics.c0 (or physics.B)")
    mach = info.get("mach")
    v = info.get("v_expected")
    if mach is None and c0 and v:
        mach = v / c0
    if mach is not None and mach > 0.1:
        found.append(f"expected Mach number v/c0 = {mach:.3g} (v ~ {v or float('nan'):.3g} m/s, c0 = "
                     f"{c0 or float('nan'):.3g} m/s) is above 0.1: density varies by ~M^2 > 1 %; "
                     f"raise physics.c0 (or physics.B)")
    return found


def check_initial_particles(particles: Particles) -> None:
    """Bad input shows as a non-finite initial state, or no fluid: refuse it before any work."""
    p = particles
    for name in ("x", "v", "rho", "p", "m", "T", "e"):
        arr = getattr(p, name)
        bad = ~np.isfinite(arr if arr.ndim == 1 else arr.sum(axis=1))
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise CaseError(f"the initial {name} of particle id {p.id[i]} is not finite ({arr[i]}); "
                            f"check the geometry and physics values of the case")
    if p.n == 0 or not np.any(p.kind == FLUID):
        raise CaseError("the case has no fluid (real) particles; check the geometry values")


def check_initial_state(case: Case) -> None:
    """The initial state must pass the checks of every step (:func:`.guard.find_divergence`):
    a case whose start already fails them is bad input."""
    check_initial_particles(case.particles)
    found = find_divergence(case.particles, case.domain, case.scheme.density_band)
    if found is not None:
        what, where = found
        p = case.particles
        ids = ", ".join(str(p.id[i]) for i in where[:3]) + (" ..." if len(where) > 3 else "")
        raise CaseError(f"the initial state already fails the run's checks: {what} (particle ids {ids}); "
                        f"check the case's physics and geometry values")
