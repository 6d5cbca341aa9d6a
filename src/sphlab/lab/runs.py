"""The lab's runs: ordinary runs (:class:`~sphlab.simulation.Simulation` with the case's outputs,
into an ordinary run folder under the lab's root), each in a process of its own, which between
two compiled calls hands the page a frame (float32 positions and one field, thinned to what a
plot shows), waits while paused, and stops with a checkpoint when asked.

A process, not a thread: the run's Python work between its calls (checks, probes, snapshots, the
outputs' thread) and the web server's (a frame's message, the page's callbacks) would otherwise
take Python's lock in turn, and each would wait for the other (docs/lab.md, "Speed"). Frames go
through a short queue; when it is full the frame is dropped, so a slow page never holds the
solver up.

The frames change nothing of the run: they are a callback between calls (:class:`LiveFrames`),
the calls are shorter (:data:`FRAME_INTERVAL_S`), and the steps never depend on the calls' size
(:mod:`sphlab.simulation.loop`), so a run made in the lab gives the same bits as the same case run
with ``sphlab run``.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..cases.base import Case, LiveCurve
from ..io.run_folder import default_run_dir
from ..particles import FLUID

FRAME_INTERVAL_S = 1.0 / 24.0
"""Wall time between two frames (24 per second), on a fixed beat. A frame is taken between two
compiled calls, so the calls last a third of it: calls cut short at the case's probe times would
otherwise make the frames late (docs/lab.md, "Speed")."""

CURVE_INTERVAL_S = 0.5
"""Wall time between two updates of the comparison curves (the plate's Fourier series costs a
few milliseconds, and a redrawn comparison plot costs the browser more than a frame)."""

MAX_POINTS = 20_000
"""Particles drawn at most (every k-th beyond): more than a plot of a few hundred pixels shows."""

MAX_RUNS = 4
"""Runs the lab holds at once by default (``sphlab lab --max-runs``)."""

PAGE_CORES = 1
"""Cores the page needs beside a run (the browser drawing the frames, this server). On a machine
with no more than this many cores beyond one, a run steps on one thread: a two-thread run's every
parallel loop would wait for the thread that lost its core to the page (docs/lab.md, "Speed")."""


def run_threads() -> str | None:
    """``SPHLAB_THREADS`` for a lab run: "1" where the machine has no core to spare for the page
    (:data:`PAGE_CORES`), else None (the run's own choice, or what the user set)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return "1" if cores <= 1 + PAGE_CORES else None


def fields_of(case: Case) -> dict[str, tuple[str, Callable]]:
    """The fields a run of ``case`` can be coloured by: name -> (label with unit, f(sim) -> one
    value per particle)."""
    if hasattr(case.scheme, "physical_pressure"):  # a fluid
        return {
            "pressure": ("p (Pa)", lambda sim: sim.scheme.physical_pressure(sim.particles)),
            "speed": ("|v| (m/s)", lambda sim: np.sqrt(np.sum(sim.particles.v ** 2, axis=1))),
            "density": ("ρ (kg/m³)", lambda sim: sim.particles.rho),
        }
    return {"temperature": ("T (°C)", lambda sim: sim.particles.T)}


@dataclass
class Frame:
    """What the page draws of a run at one moment."""

    seq: int  # 1, 2, ... in the order taken
    t: float  # simulated time (s)
    steps: int
    x: np.ndarray  # float32 (n, 2): positions of the drawn particles
    value: np.ndarray  # float32 (n,): the chosen field at them
    field: str
    curves: list[LiveCurve] | None  # the comparison curves (None: unchanged since the last frame)
    wall_s: float  # wall time since the run started


@dataclass
class Ended:
    """How a run ended, sent once by its process."""

    outcome: str  # "finished", "stopped", "diverged" or "failed"
    message: str
    summary: dict = field(default_factory=dict)
    checks: list = field(default_factory=list)  # sphlab.post.acceptance.Check
    bad_input: bool = False  # refused at set-up (a CaseError): no run folder was made


class RunLimit(Exception):
    """The lab holds as many runs as it may; the message says so."""


class LabRuns:
    """The runs of one lab server: their root folder and how many may run at once."""

    def __init__(self, root: str | Path, max_runs: int = MAX_RUNS):
        self.root = Path(root)
        self.max_runs = max_runs
        self._lock = threading.RLock()
        self.active: list[LabRun] = []
        self._count = 0
        self.context = multiprocessing.get_context("spawn")  # the server has threads: no fork

    def new_run_dir(self, case_name: str) -> Path:
        """A fresh folder name under the root: ``<case>-<date>-<time>-<n>`` (n counts this lab's
        runs: two started in the same second, before either has made its folder, differ)."""
        with self._lock:
            self._count += 1
            return default_run_dir(case_name, self.root, tag=f"-{self._count}")

    def start(self, case: Case, field: str) -> "LabRun":
        """Start a run of ``case`` coloured by ``field``; RunLimit when ``max_runs`` are running."""
        with self._lock:
            self.active = [r for r in self.active if r.alive]
            if len(self.active) >= self.max_runs:
                raise RunLimit(f"{len(self.active)} runs are going on, the most this lab runs at once "
                               f"(sphlab lab --max-runs); stop one first")
            run = LabRun(self, case, self.new_run_dir(case.name), field)
            self.active.append(run)
        try:
            run.start()
        except BaseException:
            with self._lock:
                self.active.remove(run)
            raise
        return run

    def stop_all(self, timeout: float = 30.0) -> None:
        """Stop every run (each with its checkpoint) and wait for their processes."""
        with self._lock:
            runs = list(self.active)
        for run in runs:
            run.stop()
        for run in runs:
            run.join(timeout)


class LabRun:
    """One run of the lab, as the server sees it. ``state``: "starting", "running", "paused",
    "finished", "stopped", "diverged" or "failed"; ``message`` says why it stopped."""

    def __init__(self, runs: LabRuns, case: Case, run_dir: Path, field: str):
        ctx = runs.context
        self.runs = runs
        self.case = case
        self.run_dir = run_dir
        self.fields = fields_of(case)
        names = list(self.fields)
        self.field = field if field in self.fields else names[0]
        self.outcome = ""  # once the run has ended: "finished", "stopped", "diverged" or "failed"
        self.message = ""
        self.checks: list = []
        self.summary: dict = {}
        self.bad_input = False
        self._frame: Frame | None = None
        self._frame_lock = threading.Lock()
        self._go, self._stop, self._stepping = ctx.Event(), ctx.Event(), ctx.Event()
        self._go.set()
        self._field = ctx.Value("i", names.index(self.field))
        self._queue = ctx.Queue(maxsize=4)
        self.process = ctx.Process(
            target=run_in_process, name=f"sphlab-lab-{run_dir.name}", daemon=True,
            args=(case.name, case.params, str(run_dir), self._queue, self._go, self._stop, self._stepping, self._field))
        self._reader = threading.Thread(target=self._read, name=f"sphlab-lab-{run_dir.name}", daemon=True)

    @property
    def name(self) -> str:
        """The run folder's name (the page names runs by it, never by a path)."""
        return self.run_dir.name

    @property
    def stepping(self) -> bool:
        """The run has begun its first compiled call (its set-up checks passed)."""
        return self._stepping.is_set()

    @property
    def state(self) -> str:
        if self.outcome:
            return self.outcome
        if not self._go.is_set():
            return "paused"
        return "running" if self.stepping else "starting"

    @property
    def alive(self) -> bool:
        return not self.outcome

    def start(self) -> None:
        self.process.start()
        self._reader.start()

    def pause(self) -> None:
        if not self.outcome and not self._stop.is_set():
            self._go.clear()

    def resume(self) -> None:
        self._go.set()

    def stop(self) -> None:
        """Stop at the next call boundary with a checkpoint (the folder can be resumed)."""
        self._stop.set()
        self._go.set()

    def join(self, timeout: float | None = None) -> None:
        """Wait for the run's end (its outcome is then known)."""
        if self._reader.is_alive():
            self._reader.join(timeout)

    def set_field(self, field: str) -> None:
        if field in self.fields:
            self.field = field
            self._field.value = list(self.fields).index(field)

    def latest(self) -> Frame | None:
        with self._frame_lock:
            return self._frame

    def public(self, text: str) -> str:
        """``text`` with the run folder named by its name and the lab's root by "the lab's root":
        the page never shows a file path."""
        for path, name in ((self.run_dir.resolve(), self.name), (self.run_dir, self.name),
                           (self.runs.root.resolve(), "the lab's root"), (self.runs.root, "the lab's root")):
            if str(path) not in ("", "."):
                text = text.replace(str(path), name)
        return text

    def _read(self) -> None:
        """Take the process's frames as they come (keeping the newest) until it says how it ended."""
        ended = None
        while ended is None:
            try:
                item = self._queue.get(timeout=0.2)
            except queue.Empty:
                if not self.process.is_alive() and self._queue.empty():
                    code = self.process.exitcode
                    ended = Ended("failed", f"the run's process ended without a result (exit status {code})")
                continue
            if isinstance(item, Frame):
                with self._frame_lock:
                    if item.curves is None and self._frame is not None:  # a frame not yet drawn keeps its curves
                        item.curves = self._frame.curves
                    self._frame = item
            else:
                ended = item
        self.process.join(30)
        self.summary, self.checks, self.bad_input = ended.summary, ended.checks, ended.bad_input
        self.message = self.public(ended.message)
        self.outcome = ended.outcome  # last: the page reads the final frame, then the outcome


# in the run's process ---------------------------------------------------------------------------
class LiveFrames:
    """The lab's callback between two compiled calls of its run (every call): a frame for the page
    when one is due, the wait while paused, the stop when asked (``frames``, ``go``, ``stop``,
    ``stepping``, ``field_index``: the queue and the flags the server shares with the process)."""

    def __init__(self, case: Case, frames, go, stop, stepping, field_index, server: int):
        self.fields = fields_of(case)
        self.names = list(self.fields)
        self.frames, self.go, self.stop, self.stepping, self.field_index = frames, go, stop, stepping, field_index
        self.server = server
        self.seq = 0
        self.start = time.perf_counter()
        self.next_frame = self.last_curves = -1.0  # when the next frame is due (perf_counter)
        self.last_field = -1
        self.final_sent = False  # the final state's frame is sent (at the end of the loop)

    def __call__(self, sim) -> None:
        self.stepping.set()
        if os.getppid() != self.server:  # the server is gone (killed): stop, with a checkpoint
            self.stop.set()
            self.go.set()
        now = time.perf_counter()
        if sim.t >= sim.case.t_end or sim.scheme.finished:  # the end: the final state, before the outputs
            self.publish(sim, now, final=True)
            self.final_sent = True
            return
        if now >= self.next_frame or self.field_index.value != self.last_field:
            self.publish(sim, now)
            # frames on a fixed beat (a frame late by part of a call does not delay the next),
            # never two within half an interval
            self.next_frame = max(self.next_frame + FRAME_INTERVAL_S, now + 0.5 * FRAME_INTERVAL_S)
        while not self.go.wait(0.1):
            if self.stop.is_set():
                break
        if self.stop.is_set():
            sim.request_stop()

    def publish(self, sim, now: float, final: bool = False) -> None:
        p = sim.particles
        shown = np.flatnonzero(p.kind == FLUID)
        shown = shown[:: max(1, -(-shown.size // MAX_POINTS))]
        self.last_field = self.field_index.value
        name = self.names[self.last_field]
        with np.errstate(all="ignore"):
            value = np.asarray(self.fields[name][1](sim))[shown]
            curves = None
            if final or now - self.last_curves >= CURVE_INTERVAL_S:
                curves = sim.case.definition.live_curves(sim)
                self.last_curves = now
        self.seq += 1
        frame = Frame(self.seq, sim.t, sim.steps, p.x[shown].astype(np.float32), value.astype(np.float32),
                      name, curves, now - self.start)
        try:
            if final:
                self.frames.put(frame, timeout=10)
            else:
                self.frames.put_nowait(frame)
        except queue.Full:  # the page is behind: this frame is not drawn
            pass


def ended_by(exc: BaseException, sim, stepping) -> "Ended":
    """How a lab run that raised ``exc`` ended, as the page shows it (one line)."""
    from ..config import CaseError
    from ..simulation.errors import Diverged, Interrupted
    summary = sim.summary if sim is not None else {}
    if isinstance(exc, Interrupted):
        return Ended("stopped", str(exc), summary)
    if isinstance(exc, Diverged):
        return Ended("diverged", str(exc), summary)
    if isinstance(exc, CaseError):
        return Ended("failed", str(exc), bad_input=not stepping.is_set())
    text = str(exc).splitlines()[0] if str(exc) else ""
    if isinstance(exc, OSError):  # its strerror, not its file name (a path outside the run folder)
        text = exc.strerror or ""
    return Ended("failed", f"{type(exc).__name__}: {text}", summary)


def run_in_process(case_name: str, params: dict[str, Any], run_dir: str, frames, go, stop, stepping,
                   field_index) -> None:
    """The body of a lab run's process: the case rebuilt from its resolved values, run to its end
    (or until stopped) by the runner with :class:`LiveFrames` between its calls, and last how it
    ended."""
    import signal

    from ..cases import load_case
    from ..post.acceptance import check_summary
    from ..runner import simulation_for
    from ..simulation import EveryCall

    # Ctrl-C in a terminal reaches the server and its runs alike: before the run begins it is
    # ignored here (the server stops its runs itself); during the run the time loop's own handler
    # stops it with a checkpoint, as the server would
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    server = os.getppid()
    threads = run_threads()
    if "SPHLAB_THREADS" not in os.environ and threads is not None:
        os.environ["SPHLAB_THREADS"] = threads  # (read when the run's scheme is prepared)
    ended = Ended("failed", "")
    sim = live = None
    try:
        case = load_case(case_name, params)
        live = LiveFrames(case, frames, go, stop, stepping, field_index, server)
        # calls of a third of a frame's interval (docs/lab.md)
        sim = simulation_for(case, run_dir, log=lambda line: None, callbacks=[("live_frames", live, EveryCall())],
                             call_wall_s=FRAME_INTERVAL_S / 3)
        result = sim.run()
        ended = Ended("finished", f"finished at t = {sim.t:.4g} s after {sim.steps} steps", result.summary,
                      check_summary(case.params, result.summary))
    except Exception as exc:  # shown in the page (one line); the server goes on
        ended = ended_by(exc, sim, stepping)
    finally:
        if live is not None and stepping.is_set() and not live.final_sent:  # stopped, diverged: the last state
            try:
                live.publish(sim, time.perf_counter(), final=True)
            except Exception:  # the state is unusable, or nobody reads the frames any more
                pass
        try:
            frames.put(ended, timeout=10)
        except queue.Full:  # the server is gone: nobody waits for the result
            frames.cancel_join_thread()
