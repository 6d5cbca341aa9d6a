"""Callbacks of the time loop: a function of the simulation with a schedule, registered by name
(:meth:`~sphlab.simulation.Simulation.add_callback`).

The run's own work between its compiled calls is callbacks too: the divergence guard, the probes,
the snapshots, the checkpoints and the progress bar (:mod:`.parts`), in that order, then the
ones added later (the lab's live frames, a user's own), each in the order it was added. After
every compiled call the loop runs each callback whose schedule is due. A schedule is one of:

* :class:`TimeInterval`: every so many seconds of simulated time; the loop lands on each of
  these times exactly (the time step is cut to reach it), or with ``land=False`` the callback
  runs after the first call that passes it (checkpoints: no extra stop, so writing them or not
  leaves the solution untouched), or with ``land=False, reach=True`` the call stops after the
  first step that reaches each time and the callback runs there, within one step after it (the
  3D dam break's gauges: no step is cut, so they leave the solution untouched too);
* :class:`WallTimeInterval`: every so many seconds of wall time, after the call that passes it;
* :class:`EveryCall`: between every two compiled calls (and once before the first);
* :class:`AtEnd`: once, when a run that finished has written ``summary.json``.

The steps never depend on which callbacks run: a landing time is an event time like any other
(see the determinism notes of :mod:`.loop`), and a callback only reads the state. A callback may
stop the run (``sim.request_stop()``) or raise. Its schedule's place in time is part of a
checkpoint, and so is the callback's own state where it has one (``state()`` and
``restore(state)`` methods).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable


def reached(t: float, target: float) -> bool:
    """``t`` is at ``target`` or past it, to the rounding of a sum of steps (the compiled loops
    stop a call within 1e-12 s of its end)."""
    return t >= target * (1 - 1e-12) or target - t <= 1e-12


@dataclass
class TimeInterval:
    """Every ``every`` seconds of simulated time, the first at ``every``. ``land``: the loop stops
    exactly at each time (else the callback runs after the call that passes it; with ``reach``,
    the call stops after the first step that reaches the time, and the callback runs there). The
    times are ``n every`` counted from the start (``summed``: each the previous plus ``every``,
    as the probes' times are made)."""

    every: float
    land: bool = True
    summed: bool = False
    reach: bool = False
    n: int = 1  # the number of the next time (counted form)
    next: float = math.nan  # the next time

    def __post_init__(self) -> None:
        if not self.every > 0:
            raise ValueError(f"TimeInterval(every={self.every!r}): the interval must be a positive number of seconds")
        if self.land and self.reach:
            raise ValueError("TimeInterval(land=True, reach=True): a time the loop lands on is reached; "
                             "reach=True asks for land=False")
        if math.isnan(self.next):
            self.next = self.every

    def stop_time(self) -> float:
        """The time the loop must land on next (infinite where it does not land)."""
        return self.next if self.land else math.inf

    def reach_time(self) -> float:
        """The time the next call must reach, with no step cut (infinite unless ``reach``)."""
        return self.next if self.reach else math.inf

    def due(self, sim) -> bool:
        if self.land:
            return sim.t == self.next
        return reached(sim.t, self.next)

    def passed(self, sim) -> None:
        """The callback ran at ``sim.t``: the schedule moves to the time after it."""
        if self.summed:
            self.next += self.every
            while not self.land and reached(sim.t, self.next):  # a step passed several times
                self.next += self.every
        elif self.land:
            self.n += 1
            self.next = self.every * self.n
        else:  # the first time beyond t (a call may pass several)
            self.n = math.floor(sim.t / self.every + 1e-9) + 1
            self.next = self.every * self.n

    def state(self) -> dict[str, Any]:
        return {"n": self.n, "next": self.next}

    def restore(self, state: dict[str, Any]) -> None:
        self.n, self.next = int(state["n"]), float(state["next"])


@dataclass
class WallTimeInterval:
    """Every ``seconds`` of wall time, after the compiled call that passes it."""

    seconds: float
    last: float = field(default_factory=time.perf_counter)

    def stop_time(self) -> float:
        return math.inf

    def due(self, sim) -> bool:
        return time.perf_counter() - self.last >= self.seconds

    def passed(self, sim) -> None:
        self.last = time.perf_counter()

    def state(self) -> dict[str, Any]:
        return {}

    def restore(self, state: dict[str, Any]) -> None:
        self.last = time.perf_counter()


class EveryCall:
    """Between every two compiled calls, and once before the first."""

    def stop_time(self) -> float:
        return math.inf

    def due(self, sim) -> bool:
        return True

    def passed(self, sim) -> None:
        pass

    def state(self) -> dict[str, Any]:
        return {}

    def restore(self, state: dict[str, Any]) -> None:
        pass


class AtEnd(EveryCall):
    """Once, at the end of a run that finished, when its ``summary.json`` is written (before the
    outputs beyond the run's own files: ParaView series, figures, report)."""

    def due(self, sim) -> bool:
        return False


@dataclass
class Callback:
    """``func(sim)`` run when ``schedule`` is due."""

    name: str
    func: Callable[[Any], None]
    schedule: Any


class Callbacks:
    """The callbacks of one run, by name, in the order they were added."""

    def __init__(self):
        self.by_name: dict[str, Callback] = {}

    def add(self, name: str, func: Callable[[Any], None], schedule) -> Callback:
        if name in self.by_name:
            raise ValueError(f"a callback named {name!r} is already registered")
        if not callable(func):
            raise TypeError(f"callback {name!r}: {func!r} is not callable")
        if not all(hasattr(schedule, m) for m in ("stop_time", "due", "passed")):
            raise TypeError(f"callback {name!r}: {schedule!r} is not a schedule (TimeInterval, WallTimeInterval, "
                            f"EveryCall, AtEnd)")
        callback = Callback(name, func, schedule)
        self.by_name[name] = callback
        return callback

    def __contains__(self, name: str) -> bool:
        return name in self.by_name

    def __getitem__(self, name: str) -> Callback:
        return self.by_name[name]

    def next_stop(self, t_end: float) -> float:
        """The time the next compiled calls advance to: the earliest landing time, or the end."""
        return min([t_end] + [c.schedule.stop_time() for c in self.by_name.values()])

    def next_reach(self) -> float:
        """The earliest time a call must stop at the first step that reaches (infinite if none;
        at most the time now where a schedule is due already, as after a resume)."""
        return min([math.inf] + [c.schedule.reach_time() for c in self.by_name.values()
                                 if hasattr(c.schedule, "reach_time")])

    def between_calls(self, sim) -> None:
        """Run every callback that is due now, in order."""
        for callback in list(self.by_name.values()):
            if callback.schedule.due(sim):
                callback.func(sim)
                callback.schedule.passed(sim)

    def before_first_call(self, sim) -> None:
        """The callbacks that run between all calls, once before the first."""
        for callback in list(self.by_name.values()):
            if type(callback.schedule) is EveryCall:
                callback.func(sim)

    def at_end_callbacks(self) -> list[Callback]:
        """The callbacks of the end of a run, in order."""
        return [c for c in self.by_name.values() if isinstance(c.schedule, AtEnd)]

    def state(self) -> dict[str, Any]:
        """Each callback's schedule and own state, for a checkpoint."""
        out = {}
        for name, callback in self.by_name.items():
            own = getattr(callback.func, "state", None)
            out[name] = {"schedule": callback.schedule.state(), "own": own() if callable(own) else None}
        return out

    def restore(self, state: dict[str, Any]) -> None:
        """The state of a checkpoint (:meth:`state`); callbacks it does not name keep theirs."""
        for name, saved in state.items():
            callback = self.by_name.get(name)
            if callback is None:
                continue
            callback.schedule.restore(saved["schedule"])
            restore = getattr(callback.func, "restore", None)
            if saved.get("own") is not None and callable(restore):
                restore(saved["own"])
