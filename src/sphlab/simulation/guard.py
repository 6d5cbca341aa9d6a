"""The divergence guard: checks of the state between two compiled calls (NaN or infinity, a
fluid particle outside the domain, a density outside the scheme's band), the one-line message
that says where and why, and the last good state kept on disk."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.run_folder import LAST_GOOD_NAME
from ..io.snapshots import SNAPSHOT_DIR
from ..particles import FLUID, Particles
from .soundness import state_is_sound

REPLAY_MAX_STEPS = 20_000  # a failing call is replayed step by step up to this many steps


def find_divergence(particles: Particles, domain, density_band) -> tuple[str, np.ndarray] | None:
    """What is wrong with the state and at which particles (rows), or None."""
    p = particles
    lower, upper = domain
    rho_lo, rho_hi = density_band if density_band is not None else (-np.inf, np.inf)
    if state_is_sound(p.x, p.v, p.rho, p.p, p.T, p.kind, np.asarray(lower, float) * np.ones(p.dim),
                      np.asarray(upper, float) * np.ones(p.dim), float(rho_lo), float(rho_hi)):
        return None
    fluid = p.kind == FLUID
    for name, arr in (("position", p.x), ("velocity", p.v), ("density", p.rho), ("pressure", p.p),
                      ("temperature", p.T)):
        bad = ~np.isfinite(arr) if arr.ndim == 1 else ~np.all(np.isfinite(arr), axis=1)
        if np.any(bad):
            return f"{name} is not finite", np.flatnonzero(bad)
    outside = fluid & np.any((p.x < lower) | (p.x > upper), axis=1)
    if np.any(outside):
        return "particles left the domain", np.flatnonzero(outside)
    if density_band is not None:
        lo, hi = density_band
        off = fluid & ((p.rho < lo) | (p.rho > hi))
        if np.any(off):
            return f"density outside [{lo:g}, {hi:g}] kg/m^3", np.flatnonzero(off)
    return None


def describe_divergence(particles: Particles, what: str, where: np.ndarray, steps: int, t: float, hint: str,
                        before: dict | None = None) -> str:
    """The message of a divergence: the step and time, what failed, the first particles (their
    last finite position where ``before``, the state before the call, has it) and the hint."""
    p = particles
    shown = []
    for i in where[:3]:
        x = p.x[i]
        note = ""
        if not np.all(np.isfinite(x)) and before is not None:
            x, note = before["x"][i], " (last finite position)"
        shown.append(f"id {p.id[i]} at ({', '.join(f'{c:.4g}' for c in x)}) m{note}")
    more = f" and {len(where) - 3} more" if len(where) > 3 else ""
    return (f"run diverged at step {steps}, t = {t:.6g} s: {what} "
            f"({', '.join(shown)}{more}). {hint}").strip()


def write_last_good(run_dir: Path, good: dict) -> Path | None:
    """Keep the last state that passed the checks (``snapshots/last_good.h5``); None if it
    cannot be written."""
    from ..io.checkpoint import write_state_snapshot
    path = Path(run_dir) / SNAPSHOT_DIR / LAST_GOOD_NAME
    try:
        write_state_snapshot(path, good["t"], good["steps"], good["arrays"],
                             note="the last state that passed the divergence checks")
    except OSError:
        return None
    return path
