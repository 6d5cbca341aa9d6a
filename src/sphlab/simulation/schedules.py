"""When things happen in a run, in simulated time: snapshots every ``output.every`` (t = 0, ...,
t_end, hit exactly), probes every ``probe_every`` of the case, checkpoints every
``output.checkpoint_every`` ("auto": every 10 % of t_end once the run has taken a minute)."""

from __future__ import annotations

import math
from dataclasses import dataclass

AUTO_CHECKPOINT_FRACTION = 0.1  # "auto": a checkpoint every 10 % of t_end ...
AUTO_CHECKPOINT_AFTER_S = 60.0  # ... once the run has taken this much wall time


def snapshot_count(output_every: float, t_end: float) -> int:
    """The number of snapshots of a run to ``t_end`` (the loop's schedule: t = 0, every
    ``output_every`` before t_end, t_end)."""
    n = max(int(t_end // output_every) - 2, 1)  # below the answer; the loop settles the rounding
    while min(output_every * n, t_end) < t_end:
        n += 1
    return n + 1


@dataclass
class CheckpointSchedule:
    """Checkpoints every ``every`` seconds of simulated time (0: none); ``auto``: only once the
    run has taken :data:`AUTO_CHECKPOINT_AFTER_S` of wall time."""

    every: float = 0.0
    auto: bool = False

    @classmethod
    def of(cls, setting, t_end: float) -> "CheckpointSchedule":
        """From ``output.checkpoint_every`` (a number of seconds, 0, or "auto")."""
        if setting == "auto":
            return cls(AUTO_CHECKPOINT_FRACTION * t_end, True)
        return cls(float(setting) if setting else 0.0, False)

    def first(self) -> float:
        """The time of the first checkpoint."""
        return self.every if self.every > 0 else math.inf

    def after(self, t: float) -> float:
        """The checkpoint time that follows ``t``."""
        return (math.floor(t / self.every + 1e-9) + 1) * self.every

    def due(self, t: float, next_at: float) -> bool:
        """Whether the checkpoint planned at ``next_at`` is due at time ``t``."""
        return self.every > 0 and t >= next_at * (1 - 1e-12)

    def wanted(self, wall_s: float) -> bool:
        """Whether a due checkpoint is written after ``wall_s`` of wall time."""
        return not self.auto or wall_s >= AUTO_CHECKPOINT_AFTER_S


@dataclass
class EventSchedule:
    """The events of a run, hit exactly: a snapshot every ``output_every`` (the last at
    ``t_end``), a probe every ``probe_every`` (0: none). ``n_out``: the number of the next output
    time, ``next_output`` and ``next_probe`` the times of the next ones."""

    output_every: float
    t_end: float
    probe_every: float = 0.0
    n_out: int = 1
    next_output: float = math.nan
    next_probe: float = math.nan

    def __post_init__(self) -> None:
        if math.isnan(self.next_output):
            self.next_output = min(self.output_every, self.t_end)
        if math.isnan(self.next_probe):
            self.next_probe = self.probe_every or math.inf

    def next_stop(self) -> float:
        """The time the next compiled calls advance to."""
        return min(self.next_output, self.next_probe, self.t_end)

    def reached(self, t: float) -> tuple[bool, bool]:
        """The time reached the event ``t``: (a probe is due, a snapshot is due before the end),
        and the schedule moves on to the next ones."""
        probe = t == self.next_probe
        if probe:
            self.next_probe += self.probe_every
        snapshot = False
        if t == self.next_output or t == self.t_end:
            snapshot = t < self.t_end  # the final snapshot is written at the end of the run
            self.n_out += 1
            self.next_output = min(self.output_every * self.n_out, self.t_end)
        return probe, snapshot
