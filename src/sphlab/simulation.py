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

import errno
import math
import os
import secrets
import shutil
import signal
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import _jit
from ._version import __version__
from .cases.base import Case
from .config import CaseError
from .io.atomic import TEMP_GLOB, atomic_write_json, atomic_write_text
from .io.background import BackgroundOutputs, OutputHooks
from .io.checkpoint import (
    CHECKPOINT_DIR,
    CheckpointError,
    latest_checkpoint,
    list_checkpoints,
    write_checkpoint,
)
from .io.snapshots import SNAPSHOT_DIR, write_snapshot
from .particles import FLUID

CHUNK_WALL_S = 0.2  # aim of the wall time of one compiled call
AUTO_CHECKPOINT_FRACTION = 0.1  # "auto": a checkpoint every 10 % of t_end ...
AUTO_CHECKPOINT_AFTER_S = 60.0  # ... once the run has taken this much wall time
MAX_STEPS = 1e12  # more steps than this can never finish: bad input
LONG_RUN_STEPS = 1e8  # more than this: a warning
MAX_SNAPSHOTS = 100_000
REPLAY_MAX_STEPS = 20_000  # divergence: replay the failing call step by step up to this many steps
LAST_GOOD_NAME = "last_good.h5"  # in snapshots/: the state before the step that diverged


class OutputError(OSError):
    """The output folder cannot be used (one-line message)."""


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


@dataclass
class Result:
    """What a run produced: the run folder and its summary."""

    run_dir: Path
    summary: dict[str, Any]
    case: Case = field(repr=False)

    @property
    def metrics(self) -> dict[str, Any]:
        return self.summary["metrics"]


def default_run_dir(case_name: str) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{case_name}-{stamp}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = Path(f"{base}-{k}")
    return out


def prepare_run_dir(out: Path) -> Path:
    """Create the run folder and check that it is writable, before any work."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / SNAPSHOT_DIR).mkdir(exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"x")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"output folder {out} is not writable: {exc.strerror or exc}") from None
    return out


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class Simulation:
    """Owns the state of one run and advances it to the end time or a stop condition."""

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
        self.t = 0.0
        self.steps = 0
        self.snapshot_index = 0
        self.status = "ok"
        self.probe_data: dict[str, list] = {}
        self.warnings: list[str] = []
        self.message = ""
        self.compile_s = 0.0
        self.dt_limit = float("nan")
        self.checkpoint_index = 0
        self.checkpoint_path: Path | None = None
        self.last_good_path: Path | None = None
        self._resume_from: tuple | None = None  # (path, arrays, state) when resuming
        self._signal: int | None = None
        self._wall_before = 0.0  # wall time of the earlier sessions of a resumed run
        self._stepping_before = 0.0
        self._outputs: BackgroundOutputs | None = None  # the snapshots and the output hooks, beside the solver

    # -- set-up --------------------------------------------------------------------------------
    def warn(self, message: str) -> None:
        self.warnings.append(message)
        self.log(f"warning: {message}")

    def _setup_dt(self) -> list[str]:
        """Set the scheme's time step; return warnings (not yet logged)."""
        case = self.case
        found = []
        limit = self.scheme.stable_dt()
        if case.dt == "auto":
            self.scheme.set_dt(None)
        else:
            if case.dt > limit:
                found.append(f"time.dt = {case.dt:g} s exceeds the stability limit {limit:.3g} s; "
                             f"the run may diverge (use time.dt = \"auto\")")
            self.scheme.set_dt(float(case.dt))
        self.dt_limit = limit
        used = self.scheme.dt_used()
        self.dt_fixed = float(used) if isinstance(used, (int, float, np.floating)) and used > 0 else 0.0
        return found

    def _sanity(self) -> list[str]:
        """Checks of the set-up before any work: CaseError for a run that can never finish,
        warnings (returned) for settings known to give poor or unstable results."""
        case, info, params = self.case, self.case.info, self.case.params
        found = []
        if case.dt == "auto" and not (self.dt_limit > 0 and math.isfinite(self.dt_limit)):
            raise CaseError(f"the stable time step is {self.dt_limit:g} s: no particle has a neighbour within the "
                            f"kernel support (raise physics.support_dx) or the physics values are degenerate")
        dt = self.dt_fixed if self.dt_fixed > 0 else self.dt_limit
        if dt > 0 and math.isfinite(dt):
            n_steps = case.t_end / dt
            if n_steps > MAX_STEPS:
                raise CaseError(f"time.t_end = {case.t_end:g} s at a time step of {dt:.3g} s is {n_steps:.3g} steps, "
                                f"more than a run can take ({MAX_STEPS:.0e}); use a shorter time.t_end or a larger time.dt")
            if n_steps > LONG_RUN_STEPS:
                found.append(f"about {n_steps:.3g} time steps to time.t_end = {case.t_end:g} s: a very long run")
        n_out = case.t_end / case.output_every
        if n_out > MAX_SNAPSHOTS:
            raise CaseError(f"output.every = {case.output_every:g} s writes {n_out:.3g} snapshots to time.t_end = "
                            f"{case.t_end:g} s; at most {MAX_SNAPSHOTS} (use a larger output.every)")
        every = params.get("output.checkpoint_every", 0.0)
        if isinstance(every, (int, float)) and every > 0 and case.t_end / every > MAX_SNAPSHOTS:
            raise CaseError(f"output.checkpoint_every = {every:g} s writes {case.t_end / every:.3g} checkpoints; "
                            f"at most {MAX_SNAPSHOTS} (use a larger output.checkpoint_every)")

        # resolution: h/dx and the number of particles in a kernel support (2D lattice)
        dx, h = info.get("dx"), info.get("h")
        h_dx = info.get("h_over_dx", h / dx if dx and h else None)
        radius = info.get("support_radius")
        if radius is None and h and info.get("kernel"):
            try:
                from .kernels import get_kernel
                radius = get_kernel(info["kernel"]).radius(h)
            except (KeyError, ValueError, AttributeError):
                radius = None
        if dx and radius and h_dx:
            r_dx = radius / dx
            per_support = math.pi * r_dx * r_dx
            what = (f"h/dx = {h_dx:.3g} with the {info.get('kernel', '?')} kernel: support {r_dx:.3g} dx, "
                    f"about {per_support:.0f} particles per support")
            if r_dx < 2.0:
                found.append(f"{what}; fewer than ~12 makes the SPH sums inaccurate (raise physics.support_dx)")
            elif r_dx > 4.5:
                found.append(f"{what}; more than ~60 is slow and over-smooths (lower physics.support_dx)")

        # weak compressibility: c0 against 10 sqrt(g H) and the expected Mach number
        c0, g = info.get("c0"), params.get("physics.gravity")
        height = info.get("H", info.get("column_height", params.get("geometry.depth")))
        if c0 and g and height and g > 0 and height > 0:
            c_ref = 10.0 * math.sqrt(g * height)
            if c0 < 0.99 * c_ref:
                found.append(f"c0 = {c0:.3g} m/s is below 10 sqrt(g H) = {c_ref:.3g} m/s (H = {height:.3g} m): "
                             f"density errors above ~1 %; raise physics.c0 (or physics.B)")
        mach = info.get("mach")
        v = info.get("v_expected")
        if mach is None and c0 and v:
            mach = v / c0
        if mach is not None and mach > 0.1:
            found.append(f"expected Mach number v/c0 = {mach:.3g} (v ~ {v or float('nan'):.3g} m/s, c0 = "
                         f"{c0 or float('nan'):.3g} m/s) is above 0.1: density varies by ~M^2 > 1 %; "
                         f"raise physics.c0 (or physics.B)")
        return found

    def _check_initial_state(self) -> None:
        """Bad input shows as a non-finite initial state: refuse it before any work."""
        p = self.particles
        for name in ("x", "v", "rho", "p", "m", "T", "e"):
            arr = getattr(p, name)
            bad = ~np.isfinite(arr if arr.ndim == 1 else arr.sum(axis=1))
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                raise CaseError(f"the initial {name} of particle id {p.id[i]} is not finite ({arr[i]}); "
                                f"check the geometry and physics values of the case")
        if p.n == 0 or not np.any(p.kind == FLUID):
            raise CaseError("the case has no fluid (real) particles; check the geometry values")
        try:
            self.check_state()
        except Diverged as exc:
            ids = ", ".join(str(p.id[i]) for i in exc.where[:3]) + (" ..." if len(exc.where) > 3 else "")
            raise CaseError(f"the initial state already fails the run's checks: {exc.what} (particle ids {ids}); "
                            f"check the case's physics and geometry values") from None

    # -- output --------------------------------------------------------------------------------
    @contextmanager
    def _writing(self, what):
        """Turn an OSError while writing ``what`` into a one-line WriteError (disk full...)."""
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
            raise WriteError(f"cannot write {what}: {reason}; the run stopped at step {self.steps}, "
                             f"t = {self.t:.6g} s, and the files written before are kept in {self.run_dir}") from None

    @staticmethod
    def _ensure_space(folder: Path, nbytes: int) -> None:
        """Raise OSError(ENOSPC) if ``nbytes`` cannot be written in ``folder``: a full disk must
        stop the run before the HDF5 library starts a file it cannot finish (it reports that
        badly, and may crash on exit)."""
        need = int(nbytes)
        if hasattr(os, "posix_fallocate"):
            tmp = folder / f".space-check.{secrets.token_hex(4)}.tmp"  # matches TEMP_GLOB
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            try:
                os.posix_fallocate(fd, 0, need)
                return
            except OSError as exc:
                if exc.errno in (errno.ENOSPC, errno.EDQUOT):
                    raise
            finally:
                os.close(fd)
                os.unlink(tmp)
        if shutil.disk_usage(folder).free < need:  # no fallocate here (or not on this file system)
            raise OSError(errno.ENOSPC, "No space left on device")

    def _snapshot_bytes(self) -> int:
        """A generous estimate of a snapshot's size (particle fields and a few extra fields)."""
        p = self.particles
        return int(1.1 * (sum(a.nbytes for a in p.arrays().values()) + 4 * 8 * p.n)) + 65536

    def write_snapshot(self) -> None:
        """Snapshot of the current state: its fields and a copy of the particles are taken here,
        the file is written beside the solver (:mod:`sphlab.io.background`)."""
        self._raise_output_failure()
        target = self.run_dir / SNAPSHOT_DIR / f"snapshot_{self.snapshot_index:04d}.h5"
        with self._writing(target):
            self._ensure_space(self.run_dir / SNAPSHOT_DIR, self._snapshot_bytes())
            extra = self.scheme.extra_fields(self.particles)
            if self._outputs is None:
                write_snapshot(self.run_dir, self.snapshot_index, self.t, self.steps, self.particles, extra=extra)
            else:
                copy = self.particles.copy()
                args = (self.run_dir, self.snapshot_index, self.t, self.steps, copy)
                fields = None
                if self.outputs.wants_fields:
                    fields = {"x": copy.x, "kind": copy.kind, "v": copy.v, **extra}
                self._outputs.snapshot(lambda: write_snapshot(*args, extra=extra), target, self.snapshot_index, self.t,
                                       fields)
        self.snapshot_index += 1

    def _raise_output_failure(self) -> None:
        """A snapshot written beside the solver failed: stop the run as a failed write would."""
        failed = self._outputs.failed if self._outputs is not None else None
        if failed is not None:
            path, exc = failed
            with self._writing(path):
                raise exc

    def _wait_outputs(self) -> None:
        """Every snapshot queued so far is on disk (or its failure raised)."""
        if self._outputs is not None:
            self._outputs.close_snapshots()
            self._raise_output_failure()

    def _loop_state(self) -> dict[str, Any]:
        return {
            "t": self.t, "steps": self.steps, "snapshot_index": self.snapshot_index,
            "n_out": self.n_out, "next_output": self.next_output, "next_probe": self.next_probe,
            "next_checkpoint": self.next_checkpoint, "checkpoint_index": self.checkpoint_index,
            "anchor_t": self.anchor_t, "anchor_steps": self.anchor_steps,
            "probe_data": self.probe_data, "warnings": self.warnings,
            "scheme": self.scheme.checkpoint_state(), "scheme_arrays": self._scheme_arrays(),
            "compile_s": self.compile_s,
            "wall_s": self._wall_before + (time.perf_counter() - self._wall0),
            "stepping_s": self._stepping_before + (time.perf_counter() - self._stepping_wall0),
        }

    def _scheme_arrays(self) -> dict[str, np.ndarray]:
        """Copies of the scheme's arrays beyond the particles that the next step needs."""
        return {k: np.array(v, copy=True) for k, v in self.scheme.state_arrays().items()}

    def write_checkpoint(self) -> Path:
        """Write a restart file of the current state (between two compiled calls), once every
        snapshot before it is on disk."""
        from .io.checkpoint import checkpoint_path
        self._wait_outputs()
        target = checkpoint_path(self.run_dir, self.checkpoint_index)
        with self._writing(target):
            path = write_checkpoint(self.run_dir, self.checkpoint_index, self.particles.arrays(),
                                    self._loop_state(), case_toml=self.case.to_toml())
        self.checkpoint_index += 1
        self.checkpoint_path = path
        return path

    def _maybe_checkpoint(self) -> None:
        every = self._checkpoint_every
        if every <= 0 or self.t < self.next_checkpoint * (1 - 1e-12):
            return
        self.next_checkpoint = (math.floor(self.t / every + 1e-9) + 1) * every
        if self._checkpoint_auto and time.perf_counter() - self._wall0 < AUTO_CHECKPOINT_AFTER_S:
            return
        self.write_checkpoint()

    def _probe(self) -> None:
        with np.errstate(all="ignore"):  # a probe that is undefined (0/0) records NaN
            self.case.definition.probe(self)

    # -- divergence ----------------------------------------------------------------------------
    def check_state(self) -> None:
        """Raise Diverged on NaN/inf or a particle outside the domain."""
        p = self.particles
        fluid = p.kind == FLUID
        for name, arr in (("position", p.x), ("velocity", p.v), ("density", p.rho), ("pressure", p.p),
                          ("temperature", p.T)):
            bad = ~np.isfinite(arr if arr.ndim == 1 else arr.sum(axis=1))
            if np.any(bad):
                self._diverged(f"{name} is not finite", np.flatnonzero(bad))
        lower, upper = self.case.domain
        outside = fluid & np.any((p.x < lower) | (p.x > upper), axis=1)
        if np.any(outside):
            self._diverged("particles left the domain", np.flatnonzero(outside))
        band = self.scheme.density_band
        if band is not None:
            lo, hi = band
            off = fluid & ((p.rho < lo) | (p.rho > hi))
            if np.any(off):
                self._diverged(f"density outside [{lo:g}, {hi:g}] kg/m^3", np.flatnonzero(off))

    def _describe(self, what: str, where: np.ndarray, before: dict | None = None) -> str:
        p = self.particles
        shown = []
        for i in where[:3]:
            x = p.x[i]
            note = ""
            if not np.all(np.isfinite(x)) and before is not None:
                x, note = before["x"][i], " (last finite position)"
            shown.append(f"id {p.id[i]} at ({x[0]:.4g}, {x[1]:.4g}) m{note}")
        more = f" and {len(where) - 3} more" if len(where) > 3 else ""
        hint = self.scheme.divergence_hint()
        return (f"run diverged at step {self.steps}, t = {self.t:.6g} s: {what} "
                f"({', '.join(shown)}{more}). {hint}").strip()

    def _diverged(self, what: str, where: np.ndarray) -> None:
        raise Diverged(self._describe(what, where), what=what, where=where, step=self.steps, t=self.t)

    def _save(self) -> dict[str, Any]:
        """A copy of the state before a compiled call (to replay it, or to keep it)."""
        return {"arrays": {k: v.copy() for k, v in self.particles.arrays().items()},
                "t": self.t, "steps": self.steps, "anchor_t": self.anchor_t,
                "anchor_steps": self.anchor_steps, "scheme": self.scheme.checkpoint_state(),
                "scheme_arrays": self._scheme_arrays()}

    def _restore(self, saved: dict[str, Any]) -> None:
        for name, arr in saved["arrays"].items():
            getattr(self.particles, name)[...] = arr
        self.t, self.steps = saved["t"], saved["steps"]
        self.anchor_t, self.anchor_steps = saved["anchor_t"], saved["anchor_steps"]
        self.scheme.restore_state(saved["scheme"])
        self.scheme.restore_arrays(saved["scheme_arrays"])

    def _locate_divergence(self, before: dict, exc: Diverged, t_stop: float) -> tuple[Diverged, dict]:
        """Replay the failing call one step at a time from ``before`` (the steps are the same
        whatever the call size) to find the first step that fails; return its Diverged and the
        state just before it."""
        n = self.steps - before["steps"]
        if n <= 1 or n > REPLAY_MAX_STEPS:
            return exc, before
        failed = self._save()
        self._restore(before)
        chunk, self.chunk = self.chunk, 1
        try:
            for _ in range(n):
                prev = self._save()
                steps, _ = self._advance(t_stop)
                self.steps += steps
                try:
                    self.check_state()
                except Diverged as first:
                    return first, prev
        finally:
            self.chunk = chunk
        self._restore(failed)  # the replay did not fail (it should): report the call as it was
        return exc, before

    def _write_last_good(self, good: dict) -> Path | None:
        from .io.checkpoint import write_state_snapshot
        path = self.run_dir / SNAPSHOT_DIR / LAST_GOOD_NAME
        try:
            write_state_snapshot(path, good["t"], good["steps"], good["arrays"],
                                 note="the last state that passed the divergence checks")
        except OSError:
            return None
        return path

    # -- stepping ------------------------------------------------------------------------------
    def _advance(self, t_stop: float) -> tuple[int, bool]:
        """One compiled call towards ``t_stop``; returns (steps taken, t_stop reached)."""
        p, scheme = self.particles, self.scheme
        if self.dt_fixed > 0:
            dt = self.dt_fixed
            span = t_stop - self.anchor_t
            full = max(int(math.floor(span / dt + 1e-9)), 0)  # whole steps from the last event
            t0 = self.anchor_t + self.anchor_steps * dt
            k = min(self.chunk, full - self.anchor_steps)
            if k > 0:
                steps, _ = scheme.advance(p, t0, t0 + (k + 0.5) * dt, k)
                steps = int(steps)
                self.anchor_steps += steps
                self.t = self.anchor_t + self.anchor_steps * dt
                if steps == 0 and not scheme.finished:
                    raise RuntimeError(f"the scheme made no progress at t = {self.t:g} s")
                reached = steps == k and self.anchor_steps == full and t_stop - self.t <= 1e-9 * dt
                return steps, reached
            steps = 0
            if t_stop - t0 > 1e-9 * dt:  # the remainder to the event, as one short step
                steps, _ = scheme.advance(p, t0, t_stop, 1)
                steps = int(steps)
            self.t = t_stop
            return steps, True
        steps, t = scheme.advance(p, self.t, t_stop, self.chunk)
        steps = int(steps)
        self.t = float(t)
        reached = t_stop - self.t <= 1e-12
        if steps == 0 and not reached and not scheme.finished:
            raise RuntimeError(f"the scheme made no progress at t = {self.t:g} s")
        return steps, reached

    def _on_signal(self, signum, frame) -> None:
        now = time.monotonic()
        if self._signal is None:
            self._signal, self._signal_at = signum, now
            return
        if now - self._signal_at < 1.0:  # the same signal delivered twice (a wrapper passing it on)
            return
        raise Interrupted(f"stopped by {_signal_name(signum)} again, without a new checkpoint", signum,
                          self.checkpoint_path)

    @contextmanager
    def _signals(self):
        """SIGINT and SIGTERM set a flag that the loop reads between compiled calls."""
        self._signal = None
        old = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                try:
                    old[sig] = signal.signal(sig, self._on_signal)
                except (ValueError, OSError):
                    pass
        try:
            yield
        finally:
            for sig, handler in old.items():
                try:
                    signal.signal(sig, handler)
                except (ValueError, OSError, TypeError):
                    pass

    def _interrupt(self) -> None:
        signum = self._signal
        path = self.write_checkpoint()
        self.status = "interrupted"
        self.message = (f"interrupted by {_signal_name(signum)} at step {self.steps}, t = {self.t:.6g} s; "
                        f"checkpoint {path}; continue with: sphlab resume {self.run_dir}")
        self._finish()
        raise Interrupted(self.message, signum, path)

    # -- the loop ------------------------------------------------------------------------------
    def _init_loop_state(self) -> None:
        case = self.case
        self.n_out = 1
        self.next_output = min(case.output_every, case.t_end)
        probe_every = case.definition.probe_every
        self.next_probe = probe_every if probe_every else math.inf
        self.anchor_t, self.anchor_steps = 0.0, 0
        self.next_checkpoint = self._checkpoint_every if self._checkpoint_every > 0 else math.inf

    def _setup_checkpoints(self) -> None:
        every = self.case.params.get("output.checkpoint_every", 0.0)
        self._checkpoint_auto = every == "auto"
        if self._checkpoint_auto:
            every = AUTO_CHECKPOINT_FRACTION * self.case.t_end
        self._checkpoint_every = float(every) if every else 0.0

    def run(self) -> Result:
        case = self.case
        resuming = self._resume_from is not None
        self._wall0 = time.perf_counter()
        self._stepping_wall0 = self._wall0
        self._setup_checkpoints()
        # set-up, all before the run folder is touched: bad input stops here (exit 2)
        if resuming:
            found = self._restore_checkpoint()
        else:
            with np.errstate(all="ignore"):  # degenerate values are reported by the checks below
                self.scheme.prepare(self.particles)
                found = self._setup_dt() + self._sanity()
                self._check_initial_state()
            self._init_loop_state()
        created = not self.run_dir.exists()
        prepare_run_dir(self.run_dir)
        try:
            if resuming:
                self._remove_temporaries()
            else:
                self._clear_stale()
                with self._writing(self.run_dir / "case.toml"):
                    atomic_write_text(self.run_dir / "case.toml", case.to_toml())
            for message in found:
                self.warn(message)
            if not _jit.is_cached():
                self.log("compiling kernels, first run only ...")
            self._outputs = BackgroundOutputs(self.run_dir, self.outputs)
            if not resuming:
                case.definition.on_start(self)
                self.write_snapshot()
                if case.definition.probe_every:
                    self._probe()
        except BaseException:
            self._close_outputs()
            if created and not resuming:
                shutil.rmtree(self.run_dir, ignore_errors=True)  # nothing of this run is worth keeping
            raise
        bar = self._progress_bar()
        self._stepping_wall0 = time.perf_counter()
        try:
            with self._signals():
                self._loop(bar)
                if bar is not None:
                    bar.close()
                    bar = None
                self._finish()
        except Diverged as exc:
            self.status = "diverged"
            self.message = str(exc)
            self._finish_quietly()
            raise
        except WriteError as exc:
            self.status = "failed"
            self.message = str(exc)
            self._finish_quietly()
            raise
        finally:
            if bar is not None:
                bar.close()
            self._close_outputs()
        return Result(self.run_dir, self.summary, case)

    def _close_outputs(self) -> None:
        if self._outputs is not None:
            self._outputs.close()
            self._outputs = None

    def _loop(self, bar) -> None:
        case = self.case
        t_end = case.t_end
        probe_every = case.definition.probe_every
        self.chunk = 16  # the first call includes loading (or compiling) the kernels
        first = True
        good, save_every, since_save = None, 1, 0
        while True:
            if self._signal is not None:
                self._interrupt()
            if self.t >= t_end or self.scheme.finished:
                break
            t_stop = min(self.next_output, self.next_probe, t_end)
            # a copy of the state before the call (for the divergence report): before every call
            # while that costs under 1 ms or ~2 % of the stepping, else before every few calls
            if good is None or since_save + 1 >= save_every:
                tick = time.perf_counter()
                good, since_save = self._save(), 0
                save_cost = time.perf_counter() - tick
            else:
                since_save += 1
            t_prev = self.t
            tick = time.perf_counter()
            steps, reached = self._advance(t_stop)
            elapsed = time.perf_counter() - tick
            if not first and elapsed > 0 and save_cost > 1e-3:
                save_every = max(1, min(1000, math.ceil(save_cost / (0.02 * elapsed))))
            if first:
                self.compile_s = elapsed
                if self._outputs is not None:  # the kernels are loaded: the output work may start
                    self._outputs.start()
            # aim at ~0.2 s of work per call so that the bar moves and a signal is handled promptly
            if steps > 0 and elapsed > 0 and not first:
                self.chunk = int(min(max(steps * CHUNK_WALL_S / elapsed, 1), 1_000_000))
            elif first:
                self.chunk = 256
            first = False
            if bar is not None:
                bar.update(self.t - t_prev)
                bar.set_postfix_str(f"steps {self.steps + steps}", refresh=False)
            self.steps += steps
            try:
                self.check_state()
            except Diverged as exc:
                if since_save == 0:  # saved just before this call: replay it step by step
                    exc, good = self._locate_divergence(good, exc, t_stop)
                self.last_good_path = self._write_last_good(good)
                kept = (f" The last good state (step {good['steps']}, t = {good['t']:.6g} s) is kept in "
                        f"{self.last_good_path}." if self.last_good_path else "")
                raise Diverged(self._describe(exc.what, exc.where, good["arrays"]) + kept,
                               what=exc.what, where=exc.where, step=self.steps, t=self.t) from None
            if self.scheme.finished:
                break
            if reached:
                self.t = t_stop
                self.anchor_t, self.anchor_steps = t_stop, 0
                if t_stop == self.next_probe:
                    self._probe()
                    self.next_probe += probe_every
                if t_stop == self.next_output or t_stop == t_end:
                    if t_stop < t_end:
                        self.write_snapshot()
                    self.n_out += 1
                    self.next_output = min(case.output_every * self.n_out, t_end)
            self._maybe_checkpoint()

    # -- resume --------------------------------------------------------------------------------
    @classmethod
    def from_run_dir(cls, run_dir: str | Path, *, progress: bool = True, log=None,
                     outputs: Callable[[Case], OutputHooks] | None = None) -> "Simulation":
        """A simulation that continues the run in ``run_dir`` from its newest checkpoint
        (``outputs(case)``: its output hooks, see :meth:`__init__`).

        Raises CaseError when the folder is not a run folder, has no usable checkpoint, or its
        case.toml no longer matches the checkpoint."""
        import tomllib

        from .cases import load_case
        run_dir = Path(run_dir)
        if not (run_dir / "case.toml").is_file():
            raise CaseError(f"{run_dir} is not a run folder (no case.toml in it)")
        case = load_case(run_dir / "case.toml")
        try:
            found = latest_checkpoint(run_dir)
        except CheckpointError as exc:
            raise CaseError(f"cannot resume: {exc}") from None
        if found is None:
            raise CaseError(f"{run_dir} has no checkpoint to resume from (see output.checkpoint_every)")
        path, arrays, state, case_toml = found
        try:
            same = tomllib.loads(case_toml) == tomllib.loads(case.to_toml())
        except tomllib.TOMLDecodeError:
            same = False
        if not same:
            raise CaseError(f"{run_dir}/case.toml differs from the case of checkpoint {path.name}; "
                            f"resume needs the case the run started with")
        if set(arrays) != set(case.particles.arrays()) or len(arrays["x"]) != case.particles.n:
            raise CaseError(f"checkpoint {path} does not match the particles of {run_dir}/case.toml")
        sim = cls(case, run_dir, progress=progress, log=log, outputs=outputs(case) if outputs else None)
        sim._resume_from = (path, arrays, state)
        return sim

    def _restore_checkpoint(self) -> list[str]:
        """Rebuild the state of the checkpoint: the case's probes start from the initial state
        (as in the first session), then the particles, the scheme's derived structures and its
        scalars, the probe series and the loop's counters."""
        path, arrays, state = self._resume_from
        self.case.definition.on_start(self)  # sees the initial particles, like the first session
        for name, arr in arrays.items():
            current = getattr(self.particles, name)
            if current.shape == arr.shape:
                current[...] = arr
            else:
                setattr(self.particles, name, np.array(arr, dtype=current.dtype))
        self.scheme.prepare(self.particles)  # cell lists, neighbour lists, work arrays
        self._setup_dt()
        self.scheme.restore_state(state["scheme"])
        self.scheme.restore_arrays(state.get("scheme_arrays", {}))
        for key in ("t", "steps", "snapshot_index", "n_out", "next_output", "next_probe", "next_checkpoint",
                    "checkpoint_index", "anchor_t", "anchor_steps", "probe_data", "compile_s"):
            setattr(self, key, state[key])
        self.warnings = list(state.get("warnings", []))
        self._wall_before = float(state.get("wall_s", 0.0))
        self._stepping_before = float(state.get("stepping_s", 0.0))
        self.checkpoint_path = path
        if self._checkpoint_every > 0:  # the interval may only be read now
            self.next_checkpoint = (math.floor(self.t / self._checkpoint_every + 1e-9) + 1) * self._checkpoint_every
        self.log(f"resuming {self.run_dir} from {path.name}: step {self.steps}, t = {self.t:.6g} s")
        return []

    def _remove_temporaries(self) -> None:
        """Temporary files of a killed session (never complete files)."""
        for folder in (self.run_dir, self.run_dir / SNAPSHOT_DIR, self.run_dir / CHECKPOINT_DIR,
                       self.run_dir / "probes"):
            if folder.is_dir():
                for tmp in folder.glob(TEMP_GLOB):
                    try:
                        tmp.unlink()
                    except OSError:
                        pass

    def _clear_stale(self) -> None:
        """A fresh run into a used folder: its old checkpoints and summary would belong to another run."""
        self._remove_temporaries()
        for path in [*list_checkpoints(self.run_dir), self.run_dir / "summary.json",
                     self.run_dir / SNAPSHOT_DIR / LAST_GOOD_NAME]:
            try:
                path.unlink()
            except FileNotFoundError:
                pass
            except OSError as exc:
                raise OutputError(f"output folder {self.run_dir} is not writable: {exc.strerror or exc}") from None

    # -- the end -------------------------------------------------------------------------------
    def _finish_quietly(self) -> None:
        """The summary of a failed run, if it can still be written."""
        try:
            self._finish()
        except (WriteError, OSError):
            pass

    def _finish(self) -> None:
        ok = self.status == "ok"
        if ok:
            self.write_snapshot()  # the final state
            self._wait_outputs()
        metrics = {}
        if ok:
            with self._writing(self.run_dir / "probes"):
                with np.errstate(all="ignore"):  # an undefined metric (0/0) is written as null
                    metrics = self.case.definition.finish(self)
        now = time.perf_counter()
        self.summary = {
            "case": self.case.name,
            "sphlab_version": __version__,
            "particles": self.particles.counts(),
            "steps": self.steps,
            "t_end": self.t,
            "wall_s": self._wall_before + (now - self._wall0),
            "stepping_s": self._stepping_before + (now - self._stepping_wall0),
            "first_call_s": self.compile_s,
            "status": self.status,
            "dt": self.scheme.dt_used(),
            "dt_stability_limit": self.dt_limit,
            "info": self.case.info,
            "warnings": self.warnings,
            "metrics": metrics,
        }
        if not ok:
            self.summary["message"] = self.message
        if self.status == "interrupted" and self.checkpoint_path is not None:
            self.summary["checkpoint"] = str(self.checkpoint_path)
        if self.status == "diverged" and self.last_good_path is not None:
            self.summary["last_good"] = str(self.last_good_path)
        with self._writing(self.run_dir / "summary.json"):
            atomic_write_json(self.run_dir / "summary.json", self.summary)
        if ok:  # the outputs beyond the run's own files (figures, report...)
            self.outputs.after_run(self.run_dir, self._wait_all_outputs, self._writing, self.log)

    def _wait_all_outputs(self) -> None:
        """Every output job is done (the first error of the hooks' jobs raised)."""
        if self._outputs is not None:
            self._outputs.wait()

    def _progress_bar(self):
        if not self.progress or not sys.stderr.isatty():
            return None
        from tqdm import tqdm
        return tqdm(total=self.case.t_end, initial=self.t, unit="s", unit_scale=False, desc=self.case.name,
                    bar_format="{desc}: {percentage:3.0f}%|{bar}| t = {n:.4g}/{total:.4g} s "
                               "[{elapsed}<{remaining}, {postfix}]", file=sys.stderr, leave=False)


def snapshot_count(output_every: float, t_end: float) -> int:
    """The number of snapshots of a run to ``t_end`` (the loop's schedule: t = 0, every
    ``output_every`` before t_end, t_end)."""
    n = max(int(t_end // output_every) - 2, 1)  # below the answer; the loop settles the rounding
    while min(output_every * n, t_end) < t_end:
        n += 1
    return n + 1
