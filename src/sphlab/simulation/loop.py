"""The time loop: advance the scheme in compiled calls, and between two calls run the callbacks
that are due (:mod:`.callbacks`: the divergence guard, probes, snapshots, checkpoints, the
progress bar, and any added with :meth:`Simulation.add_callback`).

The scheme advances many steps per call in compiled code; Python only runs between calls. A
call aims at :data:`~.clock.CALL_WALL_S` of wall time, so Ctrl-C (SIGINT) or SIGTERM stops the run
within that time, at a step boundary, with a checkpoint.

Determinism. The sequence of time steps never depends on where the calls stop, so a run gives
the same bits whatever its wall-clock timing, after a resume, with any number of threads (the
compiled loops are in gather form: no parallel reductions) and whichever callbacks run:

* the landing times of the callbacks (snapshots, probes, a user's) and the end are fixed
  simulated times; at each the time is set to that time exactly;
* with the adaptive (CFL) step the scheme's step depends only on the state and the next landing
  time, so a call that stops after ``max_steps`` changes nothing;
* with a fixed time step the loop keeps the clock itself, ``t_event + n dt`` from the last
  landing time (:mod:`.clock`): whole steps only, and the remainder to the landing time as one
  separate short step, so the steps never depend on how a scheme rounds its own clock;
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
from . import checkpoints
from .callbacks import Callbacks, reached as time_reached
from .clock import StepClock
from .errors import Diverged, Interrupted, WriteError, signal_name, writing
from .guard import describe_divergence, find_divergence
from .parts import add_run_parts
from .probes import ProbeRecorder
from .resume import checkpoint_to_resume
from .setup import check_initial_state, check_settings, choose_time_step
from .signals import SignalFlag
from .snapshots import SnapshotWriter
from .summary import run_summary


@dataclass
class Result:
    """What a run produced: the run folder and its summary."""

    run_dir: Path
    summary: dict[str, Any]
    case: Case = field(repr=False)

    @property
    def metrics(self) -> dict[str, Any]:
        return self.summary["metrics"]


class Simulation:
    """Owns the state of one run and advances it to the end time or a stop condition.

    :meth:`run` is the paper's flowchart around the compiled steps: set-up checks, the run
    folder, the t = 0 snapshot and probe, then :meth:`_loop` (advance to the next landing time,
    run the callbacks that are due), then :meth:`_finish` (the final snapshot, the case's
    metrics, the summary, the callbacks at the end, the outputs of the layer above). Its parts
    live beside it: set-up checks (:mod:`.setup`), the clock (:mod:`.clock`), the callbacks and
    their schedules (:mod:`.callbacks`, :mod:`.parts`), the divergence guard (:mod:`.guard`,
    :mod:`.replay`), signals (:mod:`.signals`), checkpoints (:mod:`.checkpoints`), errors
    (:mod:`.errors`)."""

    def __init__(self, case: Case, out: str | Path | None = None, *, progress: bool = True,
                 log=None, outputs: OutputHooks | None = None, call_wall_s: float | None = None):
        """``out``: the run folder (default ``runs/<case>-<timestamp>``). ``outputs``: what the run
        does beside its own files (ParaView files, figures, animation, report:
        :class:`sphlab.case_outputs.CaseOutputs`, which :func:`sphlab.runner.simulation_for`
        gives); by default nothing. ``call_wall_s``: the wall time one compiled call aims at
        (:class:`~.clock.StepClock`; the lab asks for short calls)."""
        self.case = case
        self.outputs = outputs if outputs is not None else OutputHooks()
        self.particles = case.particles
        self.scheme = case.scheme
        self.run_dir = Path(out) if out is not None else default_run_dir(case.name)
        self.log = log or (lambda msg: print(msg, file=sys.stderr))
        self.t = 0.0
        self.steps = 0
        self.calls = 0  # compiled calls so far in this session
        self.t_stop = 0.0  # the time the latest call advanced to
        self.last_call_s = 0.0  # its wall time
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
        self.stepping_end: float | None = None  # when the time stepping ended (see _finish)
        self.snapshots = SnapshotWriter(self.outputs, self._writing)
        self.clock = StepClock.aiming_at(call_wall_s)
        self.callbacks = Callbacks()
        self.parts = add_run_parts(self, progress)
        self.wall_start = self.stepping_start = time.perf_counter()
        self.summary: dict[str, Any] = {}

    def add_callback(self, name: str, func: Callable[["Simulation"], None], schedule) -> None:
        """Run ``func(sim)`` on ``schedule`` (:class:`~.callbacks.TimeInterval`,
        :class:`~.callbacks.WallTimeInterval`, :class:`~.callbacks.EveryCall`,
        :class:`~.callbacks.AtEnd`), after the callbacks registered before it. ``func`` may
        have ``state()`` and ``restore(state)`` methods: its state then travels in checkpoints."""
        self.callbacks.add(name, func, schedule)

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
            self.snapshots.open(self.run_dir)
            if not resuming:
                case.definition.on_start(self)
                self.snapshots.write(self.particles, self.scheme, self.t, self.steps)
                if "probes" in self.callbacks:
                    self.parts["probes"](self)
        except BaseException:
            self.snapshots.close()
            if created and not resuming:
                shutil.rmtree(self.run_dir, ignore_errors=True)  # nothing of this run is worth keeping
            raise
        self.stepping_start = time.perf_counter()
        try:
            with self._signals:
                self._loop()
                self._close_callbacks()
                self._finish()
        except (Diverged, WriteError) as exc:
            self.status = "diverged" if isinstance(exc, Diverged) else "failed"
            self.message = str(exc)
            self._finish_quietly()
            raise
        finally:
            self._close_callbacks()
            self.snapshots.close()
        return Result(self.run_dir, self.summary, case)

    def _loop(self) -> None:
        """The paper's flowchart: until the end time, advance in compiled calls to the next landing
        time of a callback (or the end), then run the callbacks that are due; a signal stops the
        run with a checkpoint."""
        self.callbacks.before_first_call(self)
        while True:
            if self._signals.pending is not None:
                self._interrupt()
            if self.t >= self.case.t_end or self.scheme.finished:
                break
            self.t_stop = self.callbacks.next_stop(self.case.t_end)
            t_reach = self.callbacks.next_reach()
            if time_reached(self.t, t_reach):  # due before any step (a checkpoint written before it ran)
                self.callbacks.between_calls(self)
                continue
            tick = time.perf_counter()
            steps, self.t, reached = self.clock.advance(self.scheme, self.particles, self.t, self.t_stop, t_reach)
            self.last_call_s = time.perf_counter() - tick
            self._size_calls(steps)
            self.steps += steps
            if self.scheme.finished:  # (the final snapshot and probe are those of the end)
                self.parts["divergence_guard"](self)
                break
            if reached:
                self.t = self.t_stop
                self.clock.event(self.t_stop)
            self.callbacks.between_calls(self)

    def _size_calls(self, steps: int) -> None:
        """The calls' size (:meth:`.clock.StepClock.size_calls`). The first call loads (or
        compiles) the kernels: its time is the first-call time, and the output work waits for it."""
        first = self.calls == 0
        self.calls += 1
        if first:
            self.compile_s = self.last_call_s
            self.snapshots.start()
        self.clock.size_calls(steps, self.last_call_s, first)

    def advance(self, t_stop: float) -> tuple[int, bool]:
        """One compiled call towards ``t_stop``; returns (steps taken, t_stop reached)."""
        steps, self.t, reached = self.clock.advance(self.scheme, self.particles, self.t, t_stop)
        return steps, reached

    def _finish(self) -> None:
        ok = self.status == "ok"
        if ok:
            self.snapshots.write(self.particles, self.scheme, self.t, self.steps)  # the final state
            self.snapshots.wait_snapshots()
        # the time stepping ends here: the loop and the snapshots' writes it waits for (the
        # metrics and outputs after it are the case's post-processing)
        self.stepping_end = time.perf_counter()
        metrics = {}
        if ok:
            with self._writing(self.run_dir / "probes"):
                last = self.probes.last_time()
                if "probes" in self.callbacks and (last is None or last < self.t - 1e-12):  # at the end too
                    self.parts["probes"](self)
                self.probes.write(self.run_dir)
                with np.errstate(all="ignore"):  # an undefined metric (0/0) is written as null
                    metrics = self.case.definition.finish(self)
        self.summary = run_summary(self, metrics)
        with self._writing(self.run_dir / "summary.json"):
            atomic_write_json(self.run_dir / "summary.json", self.summary)
        if ok:
            for callback in self.callbacks.at_end_callbacks():
                try:
                    callback.func(self)
                except Exception as exc:  # the run's outputs are still made
                    self.log(f"warning: callback {callback.name!r} at the end of the run failed: "
                             f"{exc.__class__.__name__}: {exc}")
            self.snapshots.after_run(self.run_dir, self._writing, self.log)  # figures, report...

    def _finish_quietly(self) -> None:
        """The summary of a failed run, if it can still be written."""
        try:
            self._finish()
        except (WriteError, OSError):
            pass

    def _close_callbacks(self) -> None:
        """The callbacks that hold something open (the progress bar) close it."""
        for callback in self.callbacks.by_name.values():
            close = getattr(callback.func, "close", None)
            if callable(close):
                close()

    def result(self) -> Result:
        """The run's result as it stands (its folder and summary)."""
        return Result(self.run_dir, self.summary, self.case)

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
                     outputs: Callable[[Case], OutputHooks] | None = None, **options) -> "Simulation":
        """A simulation that continues the run in ``run_dir`` from its newest checkpoint
        (``outputs(case)``: its output hooks, see :meth:`__init__`). Raises CaseError when the
        folder cannot be resumed (:func:`~sphlab.simulation.resume.checkpoint_to_resume`)."""
        case, found = checkpoint_to_resume(Path(run_dir))
        sim = cls(case, run_dir, progress=progress, log=log, outputs=outputs(case) if outputs else None, **options)
        sim.resume_from = found
        return sim


__all__ = ["Result", "Simulation"]
