"""The run's snapshots: the state at the output times, copied on the run's thread and written
beside the solver (:mod:`sphlab.io.background`), with the output hooks of the layer above
(ParaView files, animation frames) after each."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from ..io.atomic import ensure_space
from ..io.background import BackgroundOutputs, OutputHooks
from ..io.snapshots import SNAPSHOT_DIR, snapshot_bytes, write_snapshot


class SnapshotWriter:
    """Writes ``snapshots/snapshot_NNNN.h5`` of the run folder it is opened on, in order
    (``index``: the next number); ``writing(what)`` is the run's context that turns a failed write
    into its one-line error."""

    def __init__(self, hooks: OutputHooks, writing: Callable):
        self.hooks = hooks
        self.writing = writing
        self.index = 0
        self.run_dir: Path | None = None  # the run folder, while the run is on
        self._outputs: BackgroundOutputs | None = None  # the output thread, while the run is on

    def open(self, run_dir: Path) -> None:
        """Start the output thread (its jobs wait for :meth:`start`) for the run folder ``run_dir``."""
        self.run_dir = Path(run_dir)
        self._outputs = BackgroundOutputs(self.run_dir, self.hooks)

    def state(self) -> dict:
        """The number of the next snapshot, for a checkpoint."""
        return {"index": self.index}

    def restore(self, state: dict) -> None:
        self.index = int(state["index"])

    def start(self) -> None:
        """The run's first compiled call has returned: the output jobs may run."""
        if self._outputs is not None:
            self._outputs.start()

    def write(self, particles, scheme, t: float, steps: int) -> None:
        """Snapshot of the current state: its fields and a copy of the particles are taken here,
        the file is written beside the solver."""
        self.raise_failure()
        target = self.run_dir / SNAPSHOT_DIR / f"snapshot_{self.index:04d}.h5"
        with self.writing(target):
            ensure_space(self.run_dir / SNAPSHOT_DIR, snapshot_bytes(particles))
            extra = scheme.extra_fields(particles)
            if self._outputs is None:
                write_snapshot(self.run_dir, self.index, t, steps, particles, extra=extra)
            else:
                copy = particles.copy()
                args = (self.run_dir, self.index, t, steps, copy)
                fields = None
                if self._outputs.hooks.wants_fields:  # (the hooks as they run: on the thread, or in a process)
                    fields = {"x": copy.x, "kind": copy.kind, "v": copy.v, **extra}
                self._outputs.snapshot(lambda: write_snapshot(*args, extra=extra), target, self.index, t, fields)
        self.index += 1

    def raise_failure(self) -> None:
        """A snapshot written beside the solver failed: stop the run as a failed write would."""
        failed = self._outputs.failed if self._outputs is not None else None
        if failed is not None:
            path, exc = failed
            with self.writing(path):
                raise exc

    def wait_snapshots(self) -> None:
        """Every snapshot queued so far is on disk (or its failure raised)."""
        if self._outputs is not None:
            self._outputs.close_snapshots()
            self.raise_failure()

    def after_run(self, run_dir: Path, writing: Callable, log: Callable[[str], None]) -> None:
        """The hooks' end of a run that finished (its figures, report...), where they run."""
        if self._outputs is not None:
            self._outputs.after_run(writing, log)
        else:
            self.hooks.after_run(Path(run_dir), lambda: None, writing, log)

    def close(self) -> None:
        """Finish the jobs and stop the output thread (and the hooks' processes)."""
        if self._outputs is not None:
            self._outputs.close()
            self._outputs = None
