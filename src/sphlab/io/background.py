"""Output work beside the solver: one background thread that does, while the run goes on, what
the end of the run would otherwise wait for.

The compiled time loop releases Python's lock (``nogil``), so this thread runs on another core
while the solver steps. Once the run's first compiled call has loaded the kernels
(:meth:`BackgroundOutputs.start`), it loads the plotting library (a few tenths of a second at the
end otherwise), writes each snapshot (a copy of the state, taken on the run's thread), then its
ParaView file, and draws the snapshot's frame of the animation (cases that have one). A snapshot's write is mostly waiting for the disk (its two fsyncs: 47 of the 53 ms
of a dam-break snapshot), which the solver no longer waits for. Jobs run in order; after a failed
snapshot no later one is written, and the run's thread raises the failure (with the file's name)
at its next snapshot, checkpoint or the end. The run waits for every job before its final figures
and report, so that every file is complete when the run returns.
"""

from __future__ import annotations

import os
import sys
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Callable

NICENESS = 15
"""Scheduling priority the output thread gives itself on Linux (``nice`` +15): when the solver's
threads want both cores, the output work waits for a free moment instead of stalling them.
Measured on the dam break (2 cores, snapshots, VTK and animation frames beside the solver):
stepping 4.54 -> 4.11 s (medians of 3 alternations), the whole process A/B 0.94 (5 pairs)."""


def _yield_to_solver() -> None:
    """Lower this thread's priority (Linux, where a thread has its own nice value; elsewhere
    ``setpriority`` would reach the whole process, so nothing is done)."""
    if sys.platform.startswith("linux"):
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), NICENESS)
        except OSError:  # not allowed here: the thread keeps the process's priority
            pass


def _load_plotting() -> None:
    from .. import plots  # noqa: F401  (matplotlib, with the Agg backend)


class BackgroundOutputs:
    """Jobs of one run folder, done in order on one thread."""

    def __init__(self, run_dir: Path, *, vtk: bool, plots: bool, animation: Callable[[], object] | None = None):
        """``animation``: makes the :class:`~sphlab.plots.FrameRecorder` that draws the frames
        (called on the output thread, after the plotting library is loaded)."""
        self.run_dir = Path(run_dir)
        self.vtk = vtk
        self.vtk_written: dict[str, tuple[float, str]] = {}
        self.animation = None  # the FrameRecorder, once made
        self.animation_failed: BaseException | None = None
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sphlab-outputs",
                                        initializer=_yield_to_solver)
        self._jobs: list[Future] = []
        self.failed: tuple[Path, BaseException] | None = None  # the first snapshot that could not be written
        self._go = threading.Event()  # set by start(): the jobs queued so far may run
        if plots:
            self._jobs.append(self._pool.submit(self._after_start, _load_plotting))
            if animation is not None:
                self._jobs.append(self._pool.submit(self._after_start, self._make_animation, animation))

    def start(self) -> None:
        """Let the jobs run. Until then they wait: the run's first compiled call loads the
        compiled kernels and Numba's registries (about 0.6 s on the dam break), and the plotting
        import beside it slowed that to 1.6 s (both import modules under Python's lock)."""
        self._go.set()

    def _after_start(self, job: Callable, *args) -> None:
        self._go.wait()
        job(*args)

    def _make_animation(self, make: Callable[[], object]) -> None:
        try:
            self.animation = make()
        except Exception as exc:  # no frames: the end of the run draws the animation from the files
            self.animation_failed = exc

    def snapshot(self, write: Callable[[], Path], path: Path, frame: tuple | None = None) -> None:
        """Write a snapshot (``write()`` writes the file ``path``), then its ParaView file and
        its animation frame (``frame`` = (index, t, fields))."""
        self._jobs.append(self._pool.submit(self._after_start, self._snapshot, write, Path(path), frame))

    def _snapshot(self, write: Callable[[], Path], path: Path, frame: tuple | None) -> None:
        if self.failed is not None:
            return
        try:
            write()
        except BaseException as exc:
            self.failed = (path, exc)
            return
        if self.vtk:
            from .export import write_vtu
            self.vtk_written[path.name] = write_vtu(self.run_dir, path)
        if (frame is not None and self.animation is not None and self.animation_failed is None
                and frame[0] in self.animation.wanted):
            try:
                self.animation.add(*frame)
            except Exception as exc:  # a frame that cannot be drawn is drawn again from the files
                self.animation_failed = exc

    def close_snapshots(self) -> None:
        """Wait until every job queued so far has run (errors stay with their jobs)."""
        self.start()
        for job in list(self._jobs):
            job.exception()

    def wait(self) -> None:
        """Wait for every job; raise the first error of a ParaView file or the plotting import
        (a failed snapshot is in ``failed``)."""
        self.start()
        jobs, self._jobs = self._jobs, []
        for job in jobs:
            job.result()

    def close(self) -> None:
        """Finish the jobs (no snapshot is dropped), stop the thread."""
        self.start()
        self._pool.shutdown(wait=True)
