"""The runs of a sweep: each combination of the varied values (:class:`SweepRun`, its folder name
and the keys it sets, checked against the case's schema before anything runs), and how a worker
runs one (:func:`run_one`: an ordinary run folder through :mod:`sphlab.runner`, resumed from its
checkpoint or skipped when finished, stopped with a checkpoint once the sweep's stop event is set).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import shutil
import signal
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import CaseError, parse_value
from ..io.run_folder import read_summary

RUNS_DIR = "runs"


@dataclass(frozen=True)
class SweepRun:
    """One combination: its folder name, the varied keys' values, every key it sets and its end time (s)."""

    name: str
    values: dict[str, Any]
    overrides: dict[str, Any]
    t_end: float = math.nan


# -- the combinations ----------------------------------------------------------------------------
def parse_vary(items: list[str]) -> dict[str, list[Any]]:
    """``KEY=V1,V2,...`` items (the values as ``--set`` reads them) to {key: [values]}."""
    out: dict[str, list[Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        parts = [p.strip() for p in text.split(",")]
        if not sep or not key or not parts or any(not p for p in parts):
            raise CaseError(f"--vary {item!r} is malformed; expected KEY=V1,V2,..., e.g. "
                            f"physics.artificial_viscosity.alpha=0.1,0.2,0.3")
        if key in out:
            raise CaseError(f"--vary {key} is given twice; give all its values in one --vary {key}=V1,V2,...")
        values = [parse_value(p) for p in parts]
        if len({json.dumps(v, sort_keys=True, default=str) for v in values}) < len(values):
            raise CaseError(f"--vary {item!r} repeats a value; expected distinct values")
        out[key] = values
    return out


def _text(value: Any) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value).lower() if isinstance(value, bool) else str(value)
    return "".join(c if c.isalnum() or c in ".+-" else "_" for c in text)


def run_name(values: dict[str, Any]) -> str:
    """A folder name that says the values: the last part of each key and its value, e.g.
    ``alpha-0.1_dx-0.0065`` (the whole key where two keys end alike)."""
    short = [k.rsplit(".", 1)[-1] for k in values]
    labels = [s if short.count(s) == 1 else k.replace(".", "-") for s, k in zip(short, values)]
    return "_".join(f"{label}-{_text(v)}" for label, v in zip(labels, values.values())) or "run"


def combinations(case: str | Path, vary: dict[str, list[Any]], fixed: dict[str, Any] | None = None) -> list[SweepRun]:
    """Every combination of the varied values (in the order given, the last key fastest), each
    checked against the case's schema before anything runs (one-line CaseError naming the key)."""
    from ..cases import resolve_case
    fixed = dict(fixed or {})
    if not vary:
        raise CaseError("sweep needs at least one --vary KEY=V1,V2,...")
    both = sorted(set(vary) & set(fixed))
    if both:
        raise CaseError(f"{both[0]} is both varied (--vary) and set (--set); give it once")
    runs = []
    for combo in itertools.product(*vary.values()):
        values = dict(zip(vary, combo))
        overrides = {**fixed, **values}
        params = resolve_case(case, overrides)[1]  # raises CaseError for a bad key or value
        runs.append(SweepRun(run_name(values), values, overrides, float(params["time.t_end"])))
    names = [r.name for r in runs]
    if len(set(names)) < len(names):
        raise CaseError("two combinations give the same folder name; vary values that differ in their first "
                        "6 significant digits")
    return runs


# -- one run, on a worker ------------------------------------------------------------------------
def _worker_name() -> str:
    try:
        from distributed import get_worker
        return str(get_worker().address)
    except (ImportError, ValueError):
        return "local"


def _stop_requested(event_name: str | None) -> bool:
    if event_name is None:
        return False
    from distributed import Event
    try:
        return Event(event_name).is_set()
    except Exception:  # no scheduler to ask
        return False


def _watch_stop(sim, event_name: str | None, done: threading.Event) -> None:
    """Ask ``sim`` to stop (with a checkpoint) once the sweep's stop event is set; again every
    half second until the run ends (a request made before its loop began would be lost)."""
    if event_name is None:
        return
    from distributed import Event
    stop = Event(event_name)
    while not done.is_set():
        try:
            if stop.wait(timeout=0.5):
                sim.request_stop(signal.SIGINT)
                done.wait(0.5)
        except Exception:  # the scheduler went away: nothing more to watch
            return


def task_threads() -> None:
    """Give this task's thread the Numba thread count ``SPHLAB_THREADS`` (the local cluster's
    workers have 1: one core per run). Numba's count is per thread, and the heat scheme's loops use
    it as they find it, so a worker's run would otherwise take more threads than its core."""
    fixed = os.environ.get("SPHLAB_THREADS", "").strip()
    if fixed.isdigit() and int(fixed) >= 1:
        import numba
        numba.set_num_threads(min(int(fixed), numba.config.NUMBA_NUM_THREADS))


def run_one(case: str, overrides: dict[str, Any], run_dir: str, stop_event: str | None = None) -> dict[str, Any]:
    """Run one combination into ``run_dir`` (as ``sphlab run CASE --set ...`` would), or resume
    it from its checkpoint, or take the finished run as it is; returns its row. Once the sweep's
    ``stop_event`` is set, a run not yet started is not started (status "cancelled") and a
    running one stops at its next call boundary with a checkpoint (status "interrupted")."""
    from ..cases import load_case
    from ..io.checkpoint import list_checkpoints
    from ..runner import resumed_simulation, simulation_for
    from ..simulation import Diverged, Interrupted, OutputError, WriteError
    task_threads()
    folder = Path(run_dir)
    summary = read_summary(folder)
    row = {"status": "error", "steps": None, "wall_s": None, "worker": _worker_name(), "message": "", "metrics": {}}
    if summary.get("status") == "ok":
        return {**row, **_row_of(summary), "worker": None, "skipped": True}
    if _stop_requested(stop_event):
        return {**row, "status": "cancelled", "message": "the sweep was interrupted before this run started"}
    try:
        if folder.is_dir() and list_checkpoints(folder):
            sim = resumed_simulation(folder, log=lambda msg: None)
        else:
            if folder.exists():
                shutil.rmtree(folder)  # a run that never wrote a checkpoint starts again
            sim = simulation_for(load_case(case, overrides), folder, log=lambda msg: None)
        done = threading.Event()
        watcher = threading.Thread(target=_watch_stop, args=(sim, stop_event, done), daemon=True)
        watcher.start()
        try:
            result = sim.run()
        finally:
            done.set()
        return {**row, **_row_of(result.summary)}
    except (Diverged, Interrupted, WriteError) as exc:
        status = "diverged" if isinstance(exc, Diverged) else "interrupted" if isinstance(exc, Interrupted) \
            else "failed"
        return {**row, **_row_of(read_summary(folder)), "status": status, "message": str(exc)}
    except (CaseError, OutputError) as exc:
        return {**row, "status": "error", "message": str(exc)}


def _row_of(summary: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ("status", "steps", "wall_s"):
        if key in summary:
            out[key] = summary[key]
    if isinstance(summary.get("metrics"), dict):
        out["metrics"] = summary["metrics"]
    if summary.get("message"):
        out["message"] = summary["message"]
    return out
