"""The ways a run stops early, each with a one-line message: a folder that cannot be used, a
file that cannot be written, a divergence, a signal."""

from __future__ import annotations

import errno
import signal
from contextlib import contextmanager
from pathlib import Path
from typing import Callable

import numpy as np

from ..io.run_folder import OutputError

__all__ = ["Diverged", "Interrupted", "OutputError", "WriteError", "signal_name", "writing"]


class WriteError(RuntimeError):
    """A file could not be written during the run (disk full...); the message is one line."""


class Diverged(RuntimeError):
    """The run left the range of a sane solution; the message says where and why."""

    def __init__(self, message: str, *, what: str = "", where=None, step: int | None = None,
                 t: float | None = None):
        super().__init__(message)
        self.what = what
        self.where = np.asarray([] if where is None else where, dtype=np.int64)
        self.step = step
        self.t = t


class Interrupted(Exception):
    """The run was stopped by SIGINT or SIGTERM; a checkpoint was written (unless stopped twice)."""

    def __init__(self, message: str, signum: int, checkpoint: Path | None = None):
        super().__init__(message)
        self.signum = int(signum)
        self.checkpoint = checkpoint

    @property
    def exit_code(self) -> int:
        """128 + the signal number: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


@contextmanager
def writing(what, stopped: Callable[[], str]):
    """Turn an OSError while writing ``what`` into a one-line WriteError (disk full...);
    ``stopped()`` says where the run stopped and what is kept."""
    try:
        try:
            yield
        except RuntimeError as exc:  # the HDF5 library reports a failed write this way
            text = str(exc)
            if "errno = 28" in text or "No space left" in text:
                raise OSError(errno.ENOSPC, "No space left on device") from None
            if "errno = " in text or "write failed" in text:
                raise OSError(errno.EIO, text.splitlines()[0]) from None
            raise
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        reason = exc.strerror or str(exc) or exc.__class__.__name__
        if exc.errno == errno.ENOSPC:
            reason = "no space left on device (disk full)"
        elif exc.errno == errno.EDQUOT:
            reason = "disk quota exceeded"
        raise WriteError(f"cannot write {what}: {reason}; {stopped()}") from None
