"""The time loop: advance the scheme between events (outputs, probes, stop checks).

The scheme advances many steps per call in compiled code; Python only runs between calls:
snapshots at the output times (hit exactly), probes, checkpoints, the progress bar, the
divergence and stop checks, and signals. A call does about 0.2 s of work, so Ctrl-C (SIGINT) or
SIGTERM stops the run within that time, at a step boundary, with a checkpoint.

Determinism. The sequence of time steps never depends on where the calls stop, so a run gives
the same bits whatever its wall-clock timing, after a resume, and with any number of threads
(the compiled loops are in gather form: no parallel reductions):

* events (outputs, probes, the end) are at fixed simulated times; at an event the time is set to
  the event time exactly;
* with the adaptive (CFL) step the scheme's step depends only on the state and the next event,
  so a call that stops after ``max_steps`` changes nothing;
* with a fixed time step the loop keeps the clock itself, ``t_event + n dt`` from the last
  event: it asks for whole steps only (``max_steps`` full steps, with a target time half a step
  beyond the last) and takes the remainder to the event (if any) as one separate short step.
  So the steps never depend on how a scheme rounds its own clock (a clock counted as
  ``t0 + steps dt`` from the start of each call once made the last step before an event depend
  on where the calls started);
* checkpoints are written between calls, never at an extra stop time, so writing them (or not)
  leaves the solution untouched.

Checkpoints (``output.checkpoint_every``, s of simulated time; 0 = none; ``"auto"``, the default:
every 10 % of ``time.t_end``, once the run has taken a minute of wall time, so short runs write
none) go to ``RUN_DIR/checkpoints/`` (latest two kept); :func:`sphlab.resume` continues from the newest.
"""

from __future__ import annotations

import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .. import _jit
from ..cases.base import Case
from ..io.atomic import atomic_write_json, atomic_write_text
from ..io.background import OutputHooks
from ..io.run_folder import clear_stale, default_run_dir, prepare_run_dir, remove_temporaries
from .errors import Diverged, Interrupted, WriteError, signal_name, writing
from .resume import checkpoint_to_resume
from . import checkpoints
from .clock import StepClock
from .guard import describe_divergence, find_divergence
from .replay import StateCopies
from .schedules import CheckpointSchedule, EventSchedule
from .probes import ProbeRecorder
from .summary import run_summary
from .setup import check_initial_state, check_settings, choose_time_step
from .signals import SignalFlag
from .snapshots import SnapshotWriter

@dataclass
class Result:
    """What a run produced: the run folder and its summary."""

    run_dir: Path
    summary: dict[str, Any]
    case: Case = field(repr=False)

    @property
    def metrics(self) -> dict[str, Any]:
        return self.summary["metrics"]


def progress_bar(case: Case, t: float):
    """A tqdm bar over simulated time on a terminal, else None."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=case.t_end, initial=t, unit="s", unit_scale=False, desc=case.name,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| t = {n:.4g}/{total:.4g} s "
                           "[{elapsed}<{remaining}, {postfix}]", file=sys.stderr, leave=False)


class Simulation:
    """Owns the state of one run and advances it to the end time or a stop condition.

    :meth:`run` is the paper's flowchart around the compiled steps: set-up checks, the run
    folder, the t = 0 snapshot, then :meth:`_loop` (advance to the next event, check the state,
    write what is due), then :meth:`_finish` (the final snapshot, the case's metrics, the
    summary, the outputs of the layer above). Its parts live beside it: set-up checks
    (:mod:`.setup`), the clock (:mod:`.clock`), the events and checkpoints (:mod:`.schedules`),
    the divergence guard (:mod:`.guard`, :mod:`.replay`), signals (:mod:`.signals`), errors
    (:mod:`.errors`)."""

    def __init__(self, case: Case, out: str | Path | None = None, *, progress: bool = True,
                 log=None, outputs: OutputHooks | None = None):
        """``outputs``: what the run does beside its own files (ParaView files, figures,
        animation, report: :class:`sphlab.post.outputs.CaseOutputs`, which :func:`sphlab.run`
        passes); by default nothing."""
        self.case = case
        self.outputs = outputs if outputs is not None else OutputHooks()
        self.particles = case.particles
        self.scheme = case.scheme
        self.run_dir = Path(out) if out is not None else default_run_dir(case.name)
        self.progress = progress
        self.log = log or (lambda msg: print(msg, file=sys.stderr))
        self.on_result: Callable[[Result], None] | None = None  # called when a run that finished has
        # written summary.json, before the outputs beyond its files (figures, report...): the result at once
        self.t = 0.0
        self.steps = 0
        self.status = "ok"
        self.probes = ProbeRecorder()  # the series of the case's probes
        self.case_state: dict[str, Any] = {}  # the case's per-run values (its probes' references)
        self.warnings: list[str] = []
        self.message = ""
        self.compile_s = 0.0
        self.dt_limit = float("nan")
        self.checkpoint_index = 0
        self.checkpoint_path: Path | None = None
        self.last_good_path: Path | None = None
        self.resume_from: tuple | None = None  # (path, arrays, state) when resuming
        self._signals = SignalFlag(lambda: self.checkpoint_path)
        self.wall_s_before = 0.0  # wall time of the earlier sessions of a resumed run
        self.stepping_s_before = 0.0
        self.snapshots = SnapshotWriter(self.run_dir, self.outputs, self._writing)
        self.clock = StepClock()  # steps per call; the fixed step and its count from the last event
        self.events = EventSchedule(case.output_every, case.t_end, case.definition.probe_every)
        self.checkpoint_schedule = CheckpointSchedule.of(case.params.get("output.checkpoint_every", 0.0), case.t_end)
        self.next_checkpoint = self.checkpoint_schedule.first()
        self.wall_start = self.stepping_start = time.perf_counter()
        self.summary: dict[str, Any] = {}
        self.before_call: Callable[["Simulation"], None] | None = None  # before each compiled call and at the end (the lab's frames)

    def warn(self, message: str) -> None:
        self.warnings.append(message)
        self.log(f"warning: {message}")

    def run(self) -> Result:
        case = self.case
        resuming = self.resume_from is not None
        self.wall_start = self.stepping_start = time.perf_counter()
        # set-up, all before the run folder is touched: bad input stops here (exit 2)
        if resuming:
            found = checkpoints.restore(self)
        else:
            with np.errstate(all="ignore"):  # degenerate values are reported by the checks below
                self.scheme.prepare(self.particles)
                found = self.setup_dt() + check_settings(case, self.dt_limit, self.clock.dt_fixed)
                check_initial_state(case)
        created = not self.run_dir.exists()
        prepare_run_dir(self.run_dir)
        try:
            if resuming:
                remove_temporaries(self.run_dir)
            else:
                clear_stale(self.run_dir)
                with self._writing(self.run_dir / "case.toml"):
                    atomic_write_text(self.run_dir / "case.toml", case.to_toml())
            for message in found:
                self.warn(message)
            if not _jit.is_cached():
                self.log("compiling kernels, first run only ...")
            self.snapshots.open()
            if not resuming:
                case.definition.on_start(self)
                self.snapshots.write(self.particles, self.scheme, self.t, self.steps)
                if case.definition.probe_every:
                    self._probe()
        except BaseException:
            self.snapshots.close()
            if created and not resuming:
                shutil.rmtree(self.run_dir, ignore_errors=True)  # nothing of this run is worth keeping
            raise
        bar = progress_bar(case, self.t) if self.progress else None
        self.stepping_start = time.perf_counter()
        try:
            with self._signals:
                self._loop(bar)
                if bar is not None:
                    bar.close()
                    bar = None
                self._finish()
        except (Diverged, WriteError) as exc:
            self.status = "diverged" if isinstance(exc, Diverged) else "failed"
            self.message = str(exc)
            self._finish_quietly()
            raise
        finally:
            if bar is not None:
                bar.close()
            self.snapshots.close()
        return Result(self.run_dir, self.summary, case)

    def _loop(self, bar) -> None:
        """The paper's flowchart: until the end time, advance in compiled calls to the next event
        (a snapshot, a probe, the end), check the state after each call, and at an event write
        what is due; a checkpoint when one is due; a signal stops the run with one."""
        copies = StateCopies()  # the state before the calls, for the divergence report
        first = True
        while True:
            if self.before_call is not None:  # (also once at the end, before the outputs)
                self.before_call(self)
            if self._signals.pending is not None:
                self._interrupt()
            if self.t >= self.case.t_end or self.scheme.finished:
                break
            t_stop = self.events.next_stop()
            copies.before_call(self)
            t_prev, tick = self.t, time.perf_counter()
            steps, reached = self.advance(t_stop)
            elapsed = time.perf_counter() - tick
            copies.after_call(elapsed, first)
            self._size_calls(steps, elapsed, first)
            first = False
            if bar is not None:
                bar.update(self.t - t_prev)
                bar.set_postfix_str(f"steps {self.steps + steps}", refresh=False)
            self.steps += steps
            try:
                self.check_state()
            except Diverged as exc:  # stopped at the first step that failed, the last good state kept
                raise copies.report(self, exc, t_stop) from None
            if self.scheme.finished:
                break
            if reached:
                self._at_event(t_stop)
            self._maybe_checkpoint()

    def _size_calls(self, steps: int, elapsed: float, first: bool) -> None:
        """The calls' size (:meth:`.clock.StepClock.size_calls`). The first call loads (or
        compiles) the kernels: its time is the first-call time, and the output work waits for it."""
        if first:
            self.compile_s = elapsed
            self.snapshots.start()
        self.clock.size_calls(steps, elapsed, first)

    def _at_event(self, t_stop: float) -> None:
        """The time reached an event exactly: a probe, a snapshot (the final one is written at
        the end)."""
        self.t = t_stop
        self.clock.event(t_stop)
        probe, snapshot = self.events.reached(t_stop)
        if probe:
            self._probe()
        if snapshot:
            self.snapshots.write(self.particles, self.scheme, self.t, self.steps)

    def advance(self, t_stop: float) -> tuple[int, bool]:
        """One compiled call towards ``t_stop``; returns (steps taken, t_stop reached)."""
        steps, self.t, reached = self.clock.advance(self.scheme, self.particles, self.t, t_stop)
        return steps, reached

    def _probe(self) -> None:
        """Record what the case measures now (a probe that is undefined, 0/0, records NaN)."""
        with np.errstate(all="ignore"):
            values = self.case.definition.probe(self)
        if values:
            self.probes.record(values)

    def _finish(self) -> None:
        ok = self.status == "ok"
        if ok:
            self.snapshots.write(self.particles, self.scheme, self.t, self.steps)  # the final state
            self.snapshots.wait_snapshots()
        metrics = {}
        if ok:
            with self._writing(self.run_dir / "probes"):
                last = self.probes.last_time()
                if self.case.definition.probe_every and (last is None or last < self.t - 1e-12):  # at the end too
                    self._probe()
                self.probes.write(self.run_dir)
                with np.errstate(all="ignore"):  # an undefined metric (0/0) is written as null
                    metrics = self.case.definition.finish(self)
        self.summary = run_summary(self, metrics)
        with self._writing(self.run_dir / "summary.json"):
            atomic_write_json(self.run_dir / "summary.json", self.summary)
        if ok and self.on_result is not None:
            try:
                self.on_result(Result(self.run_dir, self.summary, self.case))
            except Exception as exc:  # the run's outputs are still made
                self.log(f"warning: the result could not be shown: {exc.__class__.__name__}: {exc}")
        if ok:  # the outputs beyond the run's own files (figures, report...)
            self.snapshots.after_run(self._writing, self.log)

    def _finish_quietly(self) -> None:
        """The summary of a failed run, if it can still be written."""
        try:
            self._finish()
        except (WriteError, OSError):
            pass

    def setup_dt(self) -> list[str]:
        """Set the scheme's time step; return warnings (not yet logged)."""
        self.dt_limit, self.clock.dt_fixed, found = choose_time_step(self.case, self.scheme)
        return found

    def check_state(self) -> None:
        """Raise Diverged on NaN/inf, a fluid particle outside the domain or a density outside
        the scheme's band (:mod:`sphlab.simulation.guard`)."""
        found = find_divergence(self.particles, self.case.domain, self.scheme.density_band)
        if found is not None:
            what, where = found
            raise Diverged(self.describe(what, where), what=what, where=where, step=self.steps, t=self.t)

    def describe(self, what: str, where: np.ndarray, before: dict | None = None) -> str:
        """The one-line message of a divergence now (:func:`.guard.describe_divergence`)."""
        return describe_divergence(self.particles, what, where, self.steps, self.t, self.scheme.divergence_hint(),
                                   before)

    def _writing(self, what):
        """Turn an OSError while writing ``what`` into a one-line WriteError (disk full...)."""
        return writing(what, lambda: f"the run stopped at step {self.steps}, t = {self.t:.6g} s, and the files "
                                     f"written before are kept in {self.run_dir}")

    def write_checkpoint(self) -> Path:
        """Write a restart file of the current state (:mod:`.checkpoints`)."""
        return checkpoints.write(self)

    def _maybe_checkpoint(self) -> None:
        if not self.checkpoint_schedule.due(self.t, self.next_checkpoint):
            return
        self.next_checkpoint = self.checkpoint_schedule.after(self.t)
        if self.checkpoint_schedule.wanted(time.perf_counter() - self.wall_start):
            self.write_checkpoint()

    def request_stop(self, signum: int = signal.SIGINT) -> None:
        """Stop at the next call boundary with a checkpoint, as on the signal ``signum`` (for a
        run in a thread, which receives no signals: a sweep's worker)."""
        self._signals.pending = signum

    def _interrupt(self) -> None:
        signum = self._signals.pending
        path = self.write_checkpoint()
        self.status = "interrupted"
        self.message = (f"interrupted by {signal_name(signum)} at step {self.steps}, t = {self.t:.6g} s; "
                        f"checkpoint {path}; continue with: sphlab resume {self.run_dir}")
        self._finish()
        raise Interrupted(self.message, signum, path)

    @classmethod
    def from_run_dir(cls, run_dir: str | Path, *, progress: bool = True, log=None,
                     outputs: Callable[[Case], OutputHooks] | None = None) -> "Simulation":
        """A simulation that continues the run in ``run_dir`` from its newest checkpoint
        (``outputs(case)``: its output hooks, see :meth:`__init__`). Raises CaseError when the
        folder cannot be resumed (:func:`~sphlab.simulation.resume.checkpoint_to_resume`)."""
        case, found = checkpoint_to_resume(Path(run_dir))
        sim = cls(case, run_dir, progress=progress, log=log, outputs=outputs(case) if outputs else None)
        sim.resume_from = found
        return sim
