"""The run's own callbacks (:mod:`.callbacks`), registered by every
:class:`~sphlab.simulation.Simulation` in this order: the divergence guard, the probes, the
snapshots, the checkpoints, the progress bar."""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np

from .callbacks import EveryCall, TimeInterval
from .errors import Diverged
from .replay import StateCopies

AUTO_CHECKPOINT_FRACTION = 0.1  # output.checkpoint_every = "auto": a checkpoint every 10 % of t_end ...
AUTO_CHECKPOINT_AFTER_S = 60.0  # ... once the run has taken this much wall time


class DivergenceGuard:
    """After every compiled call: NaN or inf, a fluid particle outside the domain or a density
    outside the scheme's band stops the run (:mod:`.guard`), at the first step that failed, with
    the last good state kept (:class:`~.replay.StateCopies`: the state after each check is the
    one the next call starts from; the callbacks after the guard only read it)."""

    def __init__(self):
        self.copies = StateCopies()

    def __call__(self, sim) -> None:
        if sim.calls > 0:
            self.copies.after_call(sim.last_call_s, sim.calls == 1)
            try:
                sim.check_state()
            except Diverged as exc:
                raise self.copies.report(sim, exc, sim.t_stop) from None
        self.copies.before_call(sim)


class Probes:
    """What the case measures (:meth:`~sphlab.cases.base.CaseDefinition.probe`) every
    ``probe_every`` of simulated time (landed on, or where ``probes_land`` is False at the first
    step that reaches each time), at t = 0 and at the end, kept in ``sim.probes``
    (:class:`~.probes.ProbeRecorder`, whose series a checkpoint carries)."""

    def __init__(self, recorder):
        self.recorder = recorder

    def __call__(self, sim) -> None:
        with np.errstate(all="ignore"):  # a probe that is undefined (0/0) records NaN
            values = sim.case.definition.probe(sim)
        if values:
            self.recorder.record(values)

    def state(self) -> dict:
        return self.recorder.state()

    def restore(self, state: dict) -> None:
        self.recorder.restore(state)

    @staticmethod
    def schedule(every: float, land: bool = True) -> TimeInterval:
        """Every ``every`` s, landed on, or (``land=False``) at the first step that reaches it."""
        return TimeInterval(every, land=land, summed=True, reach=not land)


class Snapshots:
    """A snapshot every ``output.every`` of simulated time (t = 0 is written at the start, t_end at
    the end of the run)."""

    def __call__(self, sim) -> None:
        if sim.t < sim.case.t_end:
            sim.snapshots.write(sim.particles, sim.scheme, sim.t, sim.steps)


def snapshot_count(output_every: float, t_end: float) -> int:
    """The number of snapshots of a run to ``t_end`` (t = 0, every ``output_every`` before t_end,
    t_end)."""
    n = max(int(t_end // output_every) - 2, 1)  # below the answer; the loop settles the rounding
    while min(output_every * n, t_end) < t_end:
        n += 1
    return n + 1


class Checkpoints:
    """A restart file every ``output.checkpoint_every`` of simulated time, after the call that
    passes it (no extra stop: writing one or not leaves the solution untouched); ``"auto"``: every
    10 % of t_end, once the run has taken a minute of wall time, so that short runs write none."""

    def __init__(self, auto: bool):
        self.auto = auto

    def __call__(self, sim) -> None:
        if not self.auto or time.perf_counter() - sim.wall_start >= AUTO_CHECKPOINT_AFTER_S:
            sim.write_checkpoint()

    @staticmethod
    def interval(setting, t_end: float) -> tuple[float, bool]:
        """(seconds of simulated time, auto) of ``output.checkpoint_every`` (0: none)."""
        if setting == "auto":
            return AUTO_CHECKPOINT_FRACTION * t_end, True
        return (float(setting) if setting else 0.0), False

    @staticmethod
    def schedule(every: float, t: float = 0.0) -> TimeInterval:
        """The schedule's next time beyond ``t`` (a resumed run's interval is read again)."""
        schedule = TimeInterval(every, land=False)
        if t > 0:
            schedule.n = math.floor(t / every + 1e-9) + 1
            schedule.next = every * schedule.n
        return schedule


class ProgressBar:
    """A tqdm bar over simulated time on a terminal (none elsewhere), moved after every call."""

    def __init__(self):
        self.bar = None
        self.t = 0.0

    def __call__(self, sim) -> None:
        if self.bar is None:
            if sim.calls > 0 or not sys.stderr.isatty():
                return
            from tqdm import tqdm
            self.bar = tqdm(total=sim.case.t_end, initial=sim.t, unit="s", unit_scale=False, desc=sim.case.name,
                            bar_format="{desc}: {percentage:3.0f}%|{bar}| t = {n:.4g}/{total:.4g} s "
                                       "[{elapsed}<{remaining}, {postfix}]", file=sys.stderr, leave=False)
            self.t = sim.t
            return
        self.bar.update(sim.t - self.t)
        self.t = sim.t
        self.bar.set_postfix_str(f"steps {sim.steps}", refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def add_run_parts(sim, progress: bool) -> dict[str, Any]:
    """Register the run's own callbacks on ``sim`` (:mod:`.callbacks`); returns them by name."""
    case = sim.case
    parts: dict[str, Any] = {"divergence_guard": DivergenceGuard()}
    sim.add_callback("divergence_guard", parts["divergence_guard"], EveryCall())
    if case.definition.probe_every:
        parts["probes"] = Probes(sim.probes)
        sim.add_callback("probes", parts["probes"],
                         Probes.schedule(case.definition.probe_every, case.definition.probes_land))
    parts["snapshots"] = Snapshots()
    sim.add_callback("snapshots", parts["snapshots"], TimeInterval(case.output.every))
    every, auto = Checkpoints.interval(case.output.checkpoint_every, case.t_end)
    if every > 0:
        parts["checkpoints"] = Checkpoints(auto)
        sim.add_callback("checkpoints", parts["checkpoints"], Checkpoints.schedule(every))
    if progress:
        parts["progress"] = ProgressBar()
        sim.add_callback("progress", parts["progress"], EveryCall())
    return parts
