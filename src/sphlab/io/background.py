"""Output work beside the solver: one background thread that does, while the run goes on, what
the end of the run would otherwise wait for, and, where the run's process can fork, processes of
their own for the hooks' work (:class:`HooksProcesses`).

The compiled time loop releases Python's lock (``nogil``), so this thread runs on another core
while the solver steps. Once the run's first compiled call has loaded the kernels
(:meth:`BackgroundOutputs.start`), it runs the hooks' start (the layer above loads the plotting
library there, so that the end of the run does not wait for it), writes each snapshot (a copy
of the state, taken on the run's thread), then hands it to the hooks (:class:`OutputHooks`: the
ParaView file, the snapshot's frame of the animation). A snapshot's write is mostly waiting for
the disk (its two fsyncs), which the solver then does not wait for. Jobs run in order; after a
failed snapshot no later one is written, and the run's thread raises the failure (with the
file's name) at its next snapshot, checkpoint or the end. The run waits for every job before its
final figures and report, so that every file is complete when the run returns.

The hooks' own work (ParaView files, frames, figures, report: Python and Matplotlib) runs in
forked child processes where it can (:func:`hooks_for_run`): on the output thread it would take
Python's lock in turn with the run's thread, which needs it each time a compiled call returns.
(What each of these choices measured: docs/time_stepping.md, "Output beside the solver".)
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import warnings
from contextlib import contextmanager
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Callable

NICENESS = 15
"""Scheduling priority the output thread gives itself on Linux (``nice`` +15): when the solver's
threads want both cores, the output work waits for a free moment instead of stalling them."""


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
    (:class:`sphlab.case_outputs.CaseOutputs`: ParaView files, the animation's frames, the
    figures and the report). The base does nothing: a run then writes its snapshots,
    checkpoints, probes and summary only."""

    wants_fields = False  # on_snapshot needs the snapshot's arrays (a copy taken on the run's thread)
    in_process = False  # the hooks may run in child processes (HooksProcesses): they hold no state the run reads

    def parts(self) -> list["OutputHooks"]:
        """Parts of these hooks that need nothing of each other (each may run in a process of its
        own, :class:`HooksProcesses`): here the hooks whole."""
        return [self]

    def on_start(self) -> None:
        """Where the hooks run (their process, or the output thread once the run's first compiled
        call has returned): e.g. load the plotting library."""

    def on_snapshot(self, path: Path, index: int, t: float, fields: dict | None) -> None:
        """Where the hooks run, after snapshot ``index`` (time ``t``) is written to ``path``. An
        exception here is raised by the ``wait`` that :meth:`after_run` is given."""

    def after_run(self, run_dir: Path, wait: Callable[[], None], writing: Callable, log: Callable[[str], None]) -> None:
        """On the run's thread, at the end of a run that finished (its summary is written):
        ``wait()`` waits for the output jobs (raising the first error of the hooks' own jobs),
        ``writing(what)`` is the context that turns a failed write of ``what`` into the run's
        one-line error, ``log`` prints a line."""

    def close(self) -> None:
        """Once the run is over, whether it finished or not (e.g. end the hooks' processes)."""


OUTPUT_PROCESS = True
"""Run the hooks that allow it (``OutputHooks.in_process``) in a forked child process, where the
run's process can fork safely (Linux, no other Python thread); otherwise, or with False, on the
output thread."""


def hooks_for_run(hooks: OutputHooks) -> OutputHooks:
    """The hooks a run calls: ``hooks`` in child processes, one per part (:class:`HooksProcesses`),
    where they allow it and the process can be forked, else ``hooks`` themselves (on the output
    thread). A fork copies the hooks as they are, with no pickling and no second import of the
    package; it is unsafe where another Python thread may hold a lock (a Dask worker, a notebook's
    kernel), so those runs keep the thread."""
    if OUTPUT_PROCESS and hooks.in_process and can_fork():
        return HooksProcesses(hooks.parts())
    return hooks


class HooksProcess:
    """``hooks`` run in a forked child process, in the order the run calls them: their start at
    once (the plotting import, beside the kernels' load on another core), then each snapshot, then
    their ``after_run``, whose log lines and failures come back to the run's thread (a failure
    inside ``writing(what)`` is raised again inside the run's own ``writing(what)``: the same
    one-line error). The child runs at nice +15, ignores Ctrl-C (the run stops and then closes
    it) and ends when the run's process does (its end of the pipe closes)."""

    def __init__(self, hooks: OutputHooks, others: tuple = ()):
        """``others``: the run's ends of the pipes of children forked before (closed in this one,
        so that each pipe ends when the run's process does)."""
        self._conn, child = multiprocessing.Pipe()
        sys.stdout.flush()  # (what is buffered would be written twice)
        sys.stderr.flush()
        with warnings.catch_warnings():
            # Python >= 3.12 warns that the process has other threads: Numba's workers, which the
            # child never needs (the hooks run no compiled code)
            warnings.simplefilter("ignore", DeprecationWarning)
            # os.fork, not a multiprocessing.Process: the lab's runs are daemonic processes, which
            # multiprocessing does not let have children
            self.pid = os.fork()
        if self.pid == 0:  # the child: the hooks, then out without the parent's exit handlers
            code = 1
            # the objects the child inherits (Numba's, many) out of its garbage collections: each
            # full collection would walk them and copy their pages
            gc.freeze()
            try:
                for conn in others:
                    conn.close()
                _serve_hooks(hooks, child, self._conn)
                code = 0
            finally:
                os._exit(code)
        child.close()
        self.exitcode: int | None = None
        self._lock = threading.Lock()  # (the output thread sends the snapshots, the run's thread the rest)
        self._send(("start",))

    def _send(self, message: tuple) -> None:
        with self._lock:
            try:
                self._conn.send(message)
            except OSError:  # the child is gone (a broken pipe): its end of the run says so
                pass

    def on_snapshot(self, path: Path, index: int, t: float) -> None:
        """The snapshot's file, not its arrays: the child reads them from it where it wants them.
        A message of a few hundred bytes never fills the pipe, so the output thread's next snapshot
        never waits for the child (niced, it may get no core until the solver ends, and a pipe
        full of arrays would hold the snapshots' writes up)."""
        self._send(("snapshot", path, index, t))

    def begin_after_run(self, run_dir: Path) -> None:
        self._send(("after_run", Path(run_dir)))

    def end_after_run(self, run_dir: Path, writing: Callable, log: Callable[[str], None]) -> None:
        """Wait for the child's after_run: its log lines, its failure raised here."""
        while True:
            try:
                message = self._conn.recv()
            except (EOFError, OSError):
                self._join()
                with writing(Path(run_dir)):
                    raise OSError(f"the output process ended before the outputs were made "
                                  f"(exit code {self.exitcode})")
            if message[0] == "log":
                log(message[1])
            elif message[0] == "failed":
                _, what, exc = message
                if what is None:
                    raise exc
                with writing(what):
                    raise exc
            else:  # "done"
                return

    def _join(self) -> None:
        if self.exitcode is None:
            _, status = os.waitpid(self.pid, 0)
            self.exitcode = os.waitstatus_to_exitcode(status)

    def close(self) -> None:
        self._send(("stop",))
        self._join()
        self._conn.close()


class HooksProcesses(OutputHooks):
    """The parts of a run's hooks (:meth:`OutputHooks.parts`), each in a child process of its own
    (:class:`HooksProcess`). While the solver holds both cores the children get little of them:
    most of their work comes after the loop, where the parts (the dam break's ParaView files, and
    its frames, figures and report) then take a core each instead of one after the other. Their
    ends of the run are waited for in the parts' order, so the first part's failure is the one
    raised."""

    wants_fields = False  # (each child reads the arrays it wants from the snapshot's file)

    def __init__(self, parts: list[OutputHooks]):
        self.processes: list[HooksProcess] = []
        for part in parts:
            self.processes.append(HooksProcess(part, tuple(p._conn for p in self.processes)))

    def on_snapshot(self, path: Path, index: int, t: float, fields: dict | None) -> None:
        for process in self.processes:
            process.on_snapshot(path, index, t)

    def after_run(self, run_dir: Path, wait: Callable[[], None], writing: Callable, log: Callable[[str], None]) -> None:
        wait()  # every snapshot is written and sent
        for process in self.processes:
            process.begin_after_run(run_dir)
        for process in self.processes:
            process.end_after_run(run_dir, writing, log)

    def close(self) -> None:
        """Let each child finish what it was sent (no snapshot's files are dropped), then end it."""
        for process in self.processes:
            process.close()


def can_fork() -> bool:
    """This process may fork safely: Linux, and no other Python thread (that might hold a lock)."""
    return sys.platform.startswith("linux") and threading.active_count() == 1


def side_by_side(jobs: list[Callable[[], object]]) -> list[tuple[bool, object]]:
    """Run ``jobs`` at once: each but the first in a forked child process, the first here, where
    this process can fork (:func:`can_fork`), else one after the other here. Returns, in the
    jobs' order, (True, what the job returned) or (False, the exception it raised, with the
    child's traceback as a note). What a job returns must pickle. A job whose process cannot be
    forked runs here. The children ignore Ctrl-C and leave without the parent's exit handlers;
    should this process stop before their results (Ctrl-C in the first job), it ends them and
    waits for them before the interruption goes on."""
    if len(jobs) < 2 or not can_fork():
        return [_outcome(job) for job in jobs]
    children: list[tuple[int, int, object]] = []  # (job, pid, the end of the pipe its result comes from)
    results: dict[int, tuple[bool, object]] = {}
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        for k, job in enumerate(jobs[1:], start=1):
            conn, child_end = multiprocessing.Pipe(duplex=False)
            try:
                pid = os.fork()
            except OSError:  # no process to be had: the job runs here, after the first
                conn.close()
                child_end.close()
                continue
            if pid == 0:  # the child
                code = 1
                try:
                    conn.close()
                    for _, _, other in children:
                        other.close()
                    signal.signal(signal.SIGINT, signal.SIG_IGN)
                    signal.signal(signal.SIGTERM, signal.SIG_DFL)
                    ok, value = _outcome(job)
                    child_end.send((ok, value if ok else _sendable(value)))
                    code = 0
                finally:
                    os._exit(code)
            child_end.close()
            children.append((k, pid, conn))
        forked = {k for k, _, _ in children}
        for k, job in enumerate(jobs):
            if k not in forked:
                results[k] = _outcome(job)
        while children:
            k, pid, conn = children[0]
            try:
                results[k] = conn.recv()
            except Exception:  # (ended without its result, or a result that does not unpickle)
                results[k] = (False, RuntimeError("a process beside the run's outputs ended without its result"))
            conn.close()
            os.waitpid(pid, 0)
            children.pop(0)
        return [results[k] for k in range(len(jobs))]
    finally:
        for _, pid, conn in children:  # only after an interruption: end the children, then wait
            try:
                os.kill(pid, signal.SIGTERM)
            except OSError:
                pass
            conn.close()
            os.waitpid(pid, 0)


def _outcome(job: Callable[[], object]) -> tuple[bool, object]:
    try:
        return True, job()
    except Exception as exc:
        return False, exc


class _Reported(Exception):
    """A failure already sent to the run's process."""


def _sendable(exc: BaseException) -> BaseException:
    """``exc`` with the child's traceback as a note, or a RuntimeError with its text where it
    cannot be pickled."""
    import traceback
    note = "in the output process:\n" + "".join(traceback.format_exception(exc)).rstrip()
    try:
        exc = pickle.loads(pickle.dumps(exc))
    except Exception:
        exc = RuntimeError(f"{exc.__class__.__name__}: {exc}")
    if hasattr(exc, "add_note"):
        exc.add_note(note)
    return exc


def _serve_hooks(hooks: OutputHooks, conn, parent_end) -> None:
    """The child of :class:`HooksProcess`: the hooks' calls as the messages come, until "stop" or
    the end of the pipe. A failure of the start or of a snapshot's hooks is raised where the end
    of the run waits for them (``wait`` inside its ``after_run``), as on the output thread."""
    parent_end.close()  # so that the pipe ends when the run's process does
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # (not the run's own handler, copied by the fork)
    try:
        os.nice(NICENESS)
    except OSError:
        pass
    errors: list[BaseException] = []

    def wait() -> None:
        if errors:
            raise errors[0]

    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        kind = message[0]
        if kind == "stop":
            return
        try:
            if kind == "start":
                hooks.on_start()
            elif kind == "snapshot":
                _, path, index, t = message
                fields = None
                if hooks.wants_fields:
                    from .snapshots import read_snapshot
                    fields = read_snapshot(path)[2]
                hooks.on_snapshot(path, index, t, fields)
            else:  # "after_run"
                _after_run(hooks, conn, message[1], wait)
        except BaseException as exc:  # (on_start, on_snapshot: raised by wait)
            errors.append(exc)


def _after_run(hooks: OutputHooks, conn, run_dir: Path, wait: Callable[[], None]) -> None:
    @contextmanager
    def writing(what):
        try:
            yield
        except _Reported:
            raise
        except BaseException as exc:
            conn.send(("failed", Path(what), _sendable(exc)))
            raise _Reported from None

    try:
        hooks.after_run(run_dir, wait, writing, lambda line: conn.send(("log", line)))
    except _Reported:
        return
    except BaseException as exc:
        conn.send(("failed", None, _sendable(exc)))
        return
    conn.send(("done",))


class BackgroundOutputs:
    """Jobs of one run folder, done in order on one thread."""

    def __init__(self, run_dir: Path, hooks: OutputHooks | None = None):
        self.run_dir = Path(run_dir)
        self.hooks = hooks_for_run(hooks) if hooks is not None else OutputHooks()  # (before the thread starts)
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sphlab-outputs",
                                        initializer=_yield_to_solver)
        self._jobs: list[Future] = []
        self.failed: tuple[Path, BaseException] | None = None  # the first snapshot that could not be written
        self._go = threading.Event()  # set by start(): the jobs queued so far may run
        if type(self.hooks).on_start is not OutputHooks.on_start:  # hooks with work to start
            self._jobs.append(self._pool.submit(self._after_start, self.hooks.on_start))

    def start(self) -> None:
        """Let the jobs run. Until then they wait: the run's first compiled call loads the
        compiled kernels and Numba's registries, and the plotting import beside it would slow that
        load down (both import modules under Python's lock)."""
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

    def after_run(self, writing: Callable, log: Callable[[str], None]) -> None:
        """The hooks' end of a run that finished (:meth:`OutputHooks.after_run`)."""
        self.hooks.after_run(self.run_dir, self.wait, writing, log)

    def close(self) -> None:
        """Finish the jobs (no snapshot is dropped), stop the thread and the hooks' processes."""
        self.start()
        self._pool.shutdown(wait=True)
        self.hooks.close()
