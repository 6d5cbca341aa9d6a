"""The loop's clock: how many steps each compiled call is asked for, and with a fixed time step
the time counted from the last event (see the determinism notes of :mod:`.loop`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

CALL_WALL_S = 0.2  # aim of the wall time of one compiled call


@dataclass
class StepClock:
    """``dt_fixed``: the fixed time step (0: the scheme's adaptive step). With a fixed step the
    time is ``anchor_t + anchor_steps dt``: the last event and the whole steps since, so the
    steps never depend on how a scheme rounds its own clock or where the calls stopped."""

    dt_fixed: float = 0.0
    anchor_t: float = 0.0
    anchor_steps: int = 0
    steps_per_call: int = 16  # the first call includes loading (or compiling) the kernels
    after_first_call: int = 256  # steps of the second call (the first one's time includes loading the kernels)
    call_wall_s: float | None = None  # aim of a call's wall time (None: CALL_WALL_S; the lab asks for shorter calls)

    @classmethod
    def aiming_at(cls, call_wall_s: float | None) -> "StepClock":
        """The clock of calls of ``call_wall_s`` (None: :data:`CALL_WALL_S`). Shorter calls (the
        lab's, a frame each) start their second call with 16 steps, not 256: the page would
        otherwise wait a whole 256-step call for its second frame."""
        if call_wall_s is None:
            return cls()
        return cls(call_wall_s=call_wall_s, after_first_call=16)

    def state(self) -> dict:
        """The last landing time and the fixed steps since, for a checkpoint."""
        return {"anchor_t": self.anchor_t, "anchor_steps": self.anchor_steps}

    def restore(self, state: dict) -> None:
        self.anchor_t, self.anchor_steps = float(state["anchor_t"]), int(state["anchor_steps"])

    def advance(self, scheme, particles, t: float, t_stop: float, t_reach: float = math.inf
                ) -> tuple[int, float, bool]:
        """One compiled call from ``t`` towards ``t_stop``, ending after the first step that
        reaches ``t_reach`` if that comes first (no step is cut for it); returns (steps taken,
        the new time, t_stop reached)."""
        if self.dt_fixed > 0:
            return self._advance_fixed(scheme, particles, t_stop, t_reach)
        steps, t = scheme.advance(particles, t, t_stop, self.steps_per_call, t_reach=t_reach)
        steps, t = int(steps), float(t)
        reached = t_stop - t <= 1e-12
        if steps == 0 and not reached and not scheme.finished:
            raise RuntimeError(f"the scheme made no progress at t = {t:g} s")
        return steps, t, reached

    def _advance_fixed(self, scheme, particles, t_stop: float, t_reach: float) -> tuple[int, float, bool]:
        """Whole steps only (``steps_per_call`` of them, or those that reach ``t_reach``, with a
        target half a step beyond the last), and the remainder to the event, if any, as one
        separate short step."""
        dt = self.dt_fixed
        full = max(int(math.floor((t_stop - self.anchor_t) / dt + 1e-9)), 0)  # whole steps from the last event
        t0 = self.anchor_t + self.anchor_steps * dt
        k = min(self.steps_per_call, full - self.anchor_steps)
        if t_reach < math.inf:
            k = min(k, max(int(math.ceil((t_reach - t0) / dt - 1e-9)), 1))
        if k > 0:
            steps, _ = scheme.advance(particles, t0, t0 + (k + 0.5) * dt, k)
            steps = int(steps)
            self.anchor_steps += steps
            t = self.anchor_t + self.anchor_steps * dt
            if steps == 0 and not scheme.finished:
                raise RuntimeError(f"the scheme made no progress at t = {t:g} s")
            return steps, t, steps == k and self.anchor_steps == full and t_stop - t <= 1e-9 * dt
        steps = 0
        if t_stop - t0 > 1e-9 * dt:  # the remainder to the event, as one short step
            steps, _ = scheme.advance(particles, t0, t_stop, 1)
        return int(steps), t_stop, True

    def event(self, t: float) -> None:
        """The time reached an event exactly: count the fixed steps from it."""
        self.anchor_t, self.anchor_steps = t, 0

    def size_calls(self, steps: int, elapsed: float, first: bool) -> None:
        """Aim at ``call_wall_s`` (:data:`CALL_WALL_S`) of work per call, so that the bar moves and
        a signal is handled promptly (the first call, which loads the kernels, sets
        ``after_first_call`` steps, 256). The steps themselves never depend on the calls' size
        (:mod:`.loop`)."""
        if first:
            self.steps_per_call = self.after_first_call
        elif steps > 0 and elapsed > 0:
            aim = self.call_wall_s if self.call_wall_s is not None else CALL_WALL_S
            self.steps_per_call = int(min(max(steps * aim / elapsed, 1), 1_000_000))
