"""Output work beside the solver: one background thread that does, while the run goes on, what
the end of the run would otherwise wait for.

The compiled time loop releases Python's lock (``nogil``), so this thread runs on another core
while the solver steps. Once the run's first compiled call has loaded the kernels
(:meth:`BackgroundOutputs.start`), it runs the hooks' start (the layer above loads the plotting
library there: a few tenths of a second at the end otherwise), writes each snapshot (a copy of
the state, taken on the run's thread), then hands it to the hooks (:class:`OutputHooks`: the
ParaView file, the snapshot's frame of the animation). A snapshot's write is mostly waiting for the disk (its two fsyncs: 47 of the 53 ms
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


class OutputHooks:
    """What a run does beside its own files, filled in by the layer above the time loop
    (:class:`sphlab.post.outputs.CaseOutputs`: ParaView files, the animation's frames, the
    figures and the report). The base does nothing: a run then writes its snapshots,
    checkpoints, probes and summary only."""

    wants_fields = False  # on_snapshot needs the snapshot's arrays (a copy taken on the run's thread)

    def on_start(self) -> None:
        """On the output thread, once the run's first compiled call has returned (e.g. load the
        plotting library)."""

    def on_snapshot(self, path: Path, index: int, t: float, fields: dict | None) -> None:
        """On the output thread, after snapshot ``index`` (time ``t``) is written to ``path``. An
        exception here is raised by :meth:`BackgroundOutputs.wait`."""

    def after_run(self, run_dir: Path, wait: Callable[[], None], writing: Callable, log: Callable[[str], None]) -> None:
        """On the run's thread, at the end of a run that finished (its summary is written):
        ``wait()`` waits for the output jobs (raising the first error of the hooks' own jobs),
        ``writing(what)`` is the context that turns a failed write of ``what`` into the run's
        one-line error, ``log`` prints a line."""


class BackgroundOutputs:
    """Jobs of one run folder, done in order on one thread."""

    def __init__(self, run_dir: Path, hooks: OutputHooks | None = None):
        self.run_dir = Path(run_dir)
        self.hooks = hooks if hooks is not None else OutputHooks()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sphlab-outputs",
                                        initializer=_yield_to_solver)
        self._jobs: list[Future] = []
        self.failed: tuple[Path, BaseException] | None = None  # the first snapshot that could not be written
        self._go = threading.Event()  # set by start(): the jobs queued so far may run
        if type(self.hooks).on_start is not OutputHooks.on_start:  # hooks with work to start
            self._jobs.append(self._pool.submit(self._after_start, self.hooks.on_start))

    def start(self) -> None:
        """Let the jobs run. Until then they wait: the run's first compiled call loads the
        compiled kernels and Numba's registries (about 0.6 s on the dam break), and the plotting
        import beside it slowed that to 1.6 s (both import modules under Python's lock)."""
        self._go.set()

    def _after_start(self, job: Callable, *args) -> None:
        self._go.wait()
        job(*args)

    def snapshot(self, write: Callable[[], Path], path: Path, index: int = 0, t: float = 0.0,
                 fields: dict | None = None) -> None:
        """Write a snapshot (``write()`` writes the file ``path``), then hand it to the hooks
        (``fields``: its arrays, where the hooks want them)."""
        self._jobs.append(self._pool.submit(self._after_start, self._snapshot, write, Path(path), index, t, fields))

    def _snapshot(self, write: Callable[[], Path], path: Path, index: int, t: float, fields: dict | None) -> None:
        if self.failed is not None:
            return
        try:
            write()
        except BaseException as exc:
            self.failed = (path, exc)
            return
        self.hooks.on_snapshot(path, index, t, fields)

    def close_snapshots(self) -> None:
        """Wait until every job queued so far has run (errors stay with their jobs)."""
        self.start()
        for job in list(self._jobs):
            job.exception()

    def wait(self) -> None:
        """Wait for every job; raise the first error of the hooks (a ParaView file, the
        plotting import); a failed snapshot is in ``failed``."""
        self.start()
        jobs, self._jobs = self._jobs, []
        for job in jobs:
            job.result()

    def close(self) -> None:
        """Finish the jobs (no snapshot is dropped), stop the thread."""
        self.start()
        self._pool.shutdown(wait=True)
