"""Submitting a sweep's runs to the cluster and collecting their rows as they end: the progress
bar with the running runs' simulated time, and Ctrl-C, which sets the sweep's stop event (the
runs not started are not started, the running ones stop with a checkpoint) and waits for them.
"""

from __future__ import annotations

import contextlib
import csv
import signal
import sys
import threading
import uuid
from pathlib import Path
from typing import Any

from ..io.run_folder import read_summary
from .results import RESULTS_NAME
from .runs import RUNS_DIR, SweepRun, run_one

STOP_EVENT = "sphlab-sweep-stop-{token}"  # the Dask event that asks a sweep's running runs to stop
STOP_WAIT_S = 120.0  # how long an interrupted sweep waits for its running runs to write their checkpoint


@contextlib.contextmanager
def _ctrl_c_sets(event: threading.Event):
    """While the sweep waits for its runs, SIGINT (Ctrl-C) sets ``event`` instead of raising
    KeyboardInterrupt wherever the main thread happens to be: inside Dask's client code, which
    may catch it, the interrupt could be lost. The waiting loop looks at the event every second."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, lambda signum, frame: event.set())
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _previous_rows(out: Path) -> dict[str, dict[str, str]]:
    try:
        with open(out / RESULTS_NAME, newline="", encoding="utf-8") as f:
            return {r["run"]: r for r in csv.DictReader(f)}
    except (OSError, KeyError, csv.Error):
        return {}


def _run_all(client, case_ref: str, runs: list[SweepRun], out: Path, progress: bool,
             log) -> tuple[list[dict[str, Any]], bool]:
    """Submit every run and collect the rows as they end; returns (rows, interrupted). On Ctrl-C
    the stop event is set: the runs not yet started are not started, the running ones stop with a
    checkpoint, and their rows are collected."""
    from distributed import Event, wait
    previous = _previous_rows(out)
    event_name = STOP_EVENT.format(token=uuid.uuid4().hex)
    stop = Event(event_name, client=client)
    futures = {}
    for r in runs:
        run_dir = str((out / RUNS_DIR / r.name).resolve())
        # pure=False: a rerun of the sweep reruns (or skips) each run itself, never a cached result
        futures[client.submit(run_one, case_ref, r.overrides, run_dir, event_name, pure=False,
                              key=f"sweep-{r.name}-{uuid.uuid4().hex[:8]}")] = r
    rows: dict[str, dict[str, Any]] = {}
    bar = _bar(len(runs), progress)

    def collect(future) -> None:
        r = futures[future]
        try:
            row = future.result()
        except Exception as exc:  # the worker died, or the task could not run
            row = {"status": "error", "steps": None, "wall_s": None, "worker": None,
                   "message": f"{exc.__class__.__name__}: {exc}", "metrics": {}}
        if row.pop("skipped", False):
            row["worker"] = previous.get(r.name, {}).get("worker") or None
        rows[r.name] = row
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{r.name}: {row['status']}", refresh=False)

    interrupted = False
    ctrl_c = threading.Event()
    try:
        pending = set(futures)
        with _ctrl_c_sets(ctrl_c):
            while pending:  # every second: Ctrl-C asked? (and with a bar, the runs' simulated time)
                try:
                    done, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = set()
                for future in done:
                    collect(future)
                if bar is not None:
                    bar.set_postfix_str(running_text(out, [futures[f] for f in pending]))
                if ctrl_c.is_set():  # (with nothing pending the stop path has nothing to stop)
                    raise KeyboardInterrupt
    except KeyboardInterrupt:
        interrupted = True
        log("sweep interrupted: the runs not started are not started, the running ones stop with a checkpoint")
        stop.set()
        left = [f for f in futures if futures[f].name not in rows]
        try:
            wait(left, timeout=STOP_WAIT_S)
        except TimeoutError:
            log(f"some runs did not stop within {STOP_WAIT_S:g} s; the cluster is shut down with them")
        for future in left:
            if future.done():
                collect(future)
    finally:
        if bar is not None:
            bar.close()
    missing = {"status": "cancelled", "steps": None, "wall_s": None, "worker": None,
               "message": "the sweep was interrupted", "metrics": {}}
    return [{"run": r.name, **r.values, **rows.get(r.name, missing)} for r in runs], interrupted


def simulated_time(run_dir: str | Path) -> float | None:
    """The simulated time (s) of a run's latest snapshot; None before its first."""
    import h5py
    from ..io.snapshots import list_snapshots
    files = list_snapshots(run_dir)
    if not files:
        return None
    try:
        with h5py.File(files[-1], "r") as f:
            return float(f.attrs["t"])
    except (OSError, KeyError):
        return None


def running_text(out: Path, runs: list[SweepRun], most: int = 3) -> str:
    """Where the unfinished runs that have started are in simulated time, e.g.
    ``alpha-0.1: t = 0.12/0.3 s`` (at most ``most`` of them), for the progress bar."""
    parts = []
    for r in runs:
        folder = out / RUNS_DIR / r.name
        if read_summary(folder).get("status") == "ok":
            continue
        t = simulated_time(folder)
        if t is not None:
            parts.append(f"{r.name}: t = {t:.3g}/{r.t_end:.3g} s")
    return "; ".join(parts[:most]) + (f"; {len(parts) - most} more" if len(parts) > most else "")


def _bar(total: int, progress: bool):
    if not progress or not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="run", desc="sweep", file=sys.stderr, leave=False)
