"""Where a run diverged, exactly: the state is copied before a compiled call; when the call
ends in a divergence, it is replayed from that copy one step at a time (the steps are the same
whatever the call size) to find the first step that fails, and the state just before it is kept
(``snapshots/last_good.h5``)."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .errors import Diverged
from .guard import REPLAY_MAX_STEPS, write_last_good


def scheme_arrays(scheme) -> dict[str, np.ndarray]:
    """Copies of the scheme's arrays beyond the particles that the next step needs."""
    return {k: np.array(v, copy=True) for k, v in scheme.state_arrays().items()}


def save_state(sim) -> dict[str, Any]:
    """A copy of the state before a compiled call (to replay it, or to keep it)."""
    return {"arrays": {k: v.copy() for k, v in sim.particles.arrays().items()},
            "t": sim.t, "steps": sim.steps, "clock": sim.clock.state(), "scheme": sim.scheme.checkpoint_state(),
            "scheme_arrays": scheme_arrays(sim.scheme)}


def restore_state(sim, saved: dict[str, Any]) -> None:
    for name, arr in saved["arrays"].items():
        getattr(sim.particles, name)[...] = arr
    sim.t, sim.steps = saved["t"], saved["steps"]
    sim.clock.restore(saved["clock"])
    sim.scheme.restore_state(saved["scheme"])
    sim.scheme.restore_arrays(saved["scheme_arrays"])


def locate_divergence(sim, before: dict, exc: Diverged, t_stop: float) -> tuple[Diverged, dict]:
    """Replay the failing call one step at a time from ``before`` (the steps are the same
    whatever the call size) to find the first step that fails; return its Diverged and the
    state just before it."""
    n = sim.steps - before["steps"]
    if n <= 1 or n > REPLAY_MAX_STEPS:
        return exc, before
    failed = save_state(sim)
    restore_state(sim, before)
    per_call, sim.clock.steps_per_call = sim.clock.steps_per_call, 1
    try:
        for _ in range(n):
            prev = save_state(sim)
            steps, _ = sim.advance(t_stop)
            sim.steps += steps
            try:
                sim.check_state()
            except Diverged as first:
                return first, prev
    finally:
        sim.clock.steps_per_call = per_call
    restore_state(sim, failed)  # the replay did not fail (it should): report the call as it was
    return exc, before



class StateCopies:
    """Copies of the state before the compiled calls (for the divergence report): before every
    call while a copy costs under 1 ms or ~2 % of the stepping, else before every few calls."""

    def __init__(self):
        self.good: dict[str, Any] | None = None  # the latest copy
        self.every = 1  # calls between copies
        self.since = 0  # calls since the latest copy
        self.cost = 0.0  # seconds the latest copy took

    def before_call(self, sim) -> None:
        if self.good is None or self.since + 1 >= self.every:
            tick = time.perf_counter()
            self.good, self.since = save_state(sim), 0
            self.cost = time.perf_counter() - tick
        else:
            self.since += 1

    def after_call(self, elapsed: float, first: bool) -> None:
        if not first and elapsed > 0 and self.cost > 1e-3:
            self.every = max(1, min(1000, math.ceil(self.cost / (0.02 * elapsed))))

    @property
    def just_before_the_call(self) -> bool:
        """The latest copy was taken just before the latest call (it can be replayed)."""
        return self.since == 0

    def report(self, sim, exc: Diverged, t_stop: float) -> Diverged:
        """The Diverged to raise for the latest call: at the first step that failed (the call is
        replayed step by step from the copy before it, when there is one), with the last good
        state kept on disk (:func:`.guard.write_last_good`)."""
        good = self.good
        if self.just_before_the_call:
            exc, good = locate_divergence(sim, good, exc, t_stop)
        path = sim.last_good_path = write_last_good(sim.run_dir, good)
        kept = (f" The last good state (step {good['steps']}, t = {good['t']:.6g} s) is kept in {path}."
                if path else "")
        return Diverged(sim.describe(exc.what, exc.where, good["arrays"]) + kept,
                        what=exc.what, where=exc.where, step=sim.steps, t=sim.t)
