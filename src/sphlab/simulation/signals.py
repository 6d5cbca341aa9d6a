"""SIGINT and SIGTERM during a run: the handlers set a flag that the time loop reads between
compiled calls (it then writes a checkpoint and stops); the same signal again, a second or more
later, stops at once without a new checkpoint."""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path
from typing import Callable

from .errors import Interrupted, signal_name


class SignalFlag:
    """Installs the handlers while in its ``with`` block (main thread only); ``pending`` is the
    signal number received, or None."""

    def __init__(self, checkpoint: Callable[[], Path | None]):
        """``checkpoint()``: the latest checkpoint (named when a second signal stops the run)."""
        self.checkpoint = checkpoint
        self.pending: int | None = None
        self._at = 0.0
        self._old: dict = {}

    def _handle(self, signum, frame) -> None:
        now = time.monotonic()
        if self.pending is None:
            self.pending, self._at = signum, now
            return
        if now - self._at < 1.0:  # the same signal delivered twice (a wrapper passing it on)
            return
        raise Interrupted(f"stopped by {signal_name(signum)} again, without a new checkpoint", signum,
                          self.checkpoint())

    def __enter__(self) -> "SignalFlag":
        self.pending = None
        self._old = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                try:
                    self._old[sig] = signal.signal(sig, self._handle)
                except (ValueError, OSError):
                    pass
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._old.items():
            try:
                signal.signal(sig, handler)
            except (ValueError, OSError, TypeError):
                pass
        self._old = {}
