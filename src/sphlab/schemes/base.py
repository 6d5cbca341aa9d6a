"""The scheme interface: every hook the time loop (:class:`sphlab.simulation.Simulation`) calls,
named, with its default. A scheme is a composition of physical terms with its compiled time
loop; the simulation knows it only through these methods (never by looking for attributes).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..particles import Particles


class Scheme:
    """Base of the schemes. Subclasses implement :meth:`prepare`, :meth:`stable_dt`,
    :meth:`set_dt`, :meth:`dt_used` and :meth:`advance`; the other hooks have defaults."""

    name = "scheme"
    finished = False  # True once the scheme has reached its own end (e.g. a steady state)
    density_band: tuple[float, float] | None = None  # (lo, hi) kg/m^3: a fluid density outside is a divergence

    def prepare(self, particles: Particles) -> None:
        """Build what the time loop needs for these particles (neighbour structures, work
        arrays). Called before the first step and again on resume."""
        raise NotImplementedError

    def stable_dt(self) -> float:
        """The largest stable time step of the current set-up (s)."""
        raise NotImplementedError

    def set_dt(self, dt: float | None) -> None:
        """A fixed time step (s), or None for the scheme's own stable step."""
        raise NotImplementedError

    def dt_used(self) -> Any:
        """The time step the run used, for summary.json (a number, or a description)."""
        raise NotImplementedError

    def advance(self, particles: Particles, t: float, t_stop: float, max_steps: int,
                t_reach: float = math.inf) -> tuple[int, float]:
        """Advance at most ``max_steps`` steps, to ``t_stop`` at the latest (the last step cut to
        land on it), and no further than the first step that reaches ``t_reach`` (no step cut for
        it); (steps, new time)."""
        raise NotImplementedError

    def extra_fields(self, particles: Particles) -> dict[str, np.ndarray]:
        """Derived fields a snapshot holds beside the particle arrays (by name)."""
        return {}

    def checkpoint_state(self) -> dict[str, Any]:
        """The scheme's run-time numbers a resume needs beyond the particles (plain scalars)."""
        return {}

    def restore_state(self, state: dict[str, Any]) -> None:
        """Set the numbers :meth:`checkpoint_state` gave (after :meth:`prepare`)."""

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Arrays beyond the particles that the next step needs (by name); none by default."""
        return {}

    def restore_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Set the arrays :meth:`state_arrays` gave (after :meth:`prepare`)."""

    def divergence_hint(self) -> str:
        """A sentence on the likely cause when a run of this scheme diverges ("" if none)."""
        return ""
