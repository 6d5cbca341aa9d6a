"""Shared tools of the benchmarks: statistics, result rows, the machine, memory, the table."""

from __future__ import annotations

import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterable

REPO_ROOT = Path(__file__).resolve().parent.parent
RESULTS_DIR = Path(__file__).resolve().parent / "results"


def log(message: str) -> None:
    """Progress lines go to stderr; the table goes to stdout."""
    print(message, file=sys.stderr, flush=True)


# -- statistics and rows ------------------------------------------------------------------------
def summarise(samples: Iterable[float]) -> dict[str, Any]:
    values = [float(v) for v in samples if v is not None and not math.isnan(float(v))]
    if not values:
        return {"median": None, "min": None, "max": None, "runs": 0}
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "runs": len(values)}


def make_row(section: str, benchmark: str, metric: str, unit: str, samples: Iterable[float], *,
             particles: int | None = None, note: str = "") -> dict[str, Any]:
    """One figure: the median of the samples, with their min and max."""
    samples = [float(v) for v in samples]
    return {"section": section, "benchmark": benchmark, "particles": particles, "metric": metric,
            "unit": unit, **summarise(samples), "samples": samples, "note": note}


def time_repeated(fn: Callable[[], Any], min_time: float = 0.2, max_calls: int = 100_000) -> float:
    """Seconds per call of ``fn``: calls it until ``min_time`` has passed (at least once)."""
    calls = 0
    t0 = time.perf_counter()
    while True:
        fn()
        calls += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= min_time or calls >= max_calls:
            return elapsed / calls


# -- the machine --------------------------------------------------------------------------------
def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _meminfo_gib() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) / 2 ** 20
    except OSError:
        pass
    return None


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT, capture_output=True,
                             text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO_ROOT,
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() + (" (modified)" if dirty.stdout.strip() else "")


def machine_info() -> dict[str, Any]:
    import numba
    import numpy

    import sphlab

    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    try:
        load = [round(v, 2) for v in os.getloadavg()]
    except OSError:
        load = None
    return {
        "cpu_model": _cpu_model(),
        "cores": os.cpu_count(),
        "cores_usable": usable,
        "memory_gib": _meminfo_gib(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
        "numba_threads": numba.get_num_threads(),
        "sphlab": sphlab.__version__,
        "git_commit": _git_commit(),
        "load_average_at_start": load,
    }


def threading_layer() -> str:
    import numba
    try:
        return numba.threading_layer()
    except ValueError:  # no parallel region has run in this process
        return "not started"


def describe_machine(m: dict[str, Any]) -> str:
    mem = f", {m['memory_gib']:.0f} GiB" if m.get("memory_gib") else ""
    return (f"machine: {m['cpu_model']}; {m['cores']} cores ({m['cores_usable']} usable){mem}; "
            f"numba {m['numba']} ({m['numba_threads']} threads, layer {m.get('threading_layer', '?')}), "
            f"numpy {m['numpy']}, python {m['python']}; sphlab {m['sphlab']}"
            + (f" at {m['git_commit']}" if m.get("git_commit") else "")
            + (f"; load average {m['load_average_at_start']}" if m.get("load_average_at_start") else ""))


# -- memory -------------------------------------------------------------------------------------
def _status_kib(key: str) -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def current_rss_bytes() -> int | None:
    """Resident set size now (/proc/self/status VmRSS), bytes."""
    kib = _status_kib("VmRSS")
    return None if kib is None else kib * 1024


def peak_rss_bytes() -> int:
    """Peak resident set size of this process, bytes: /proc/self/status VmHWM where there is one,
    else getrusage's ru_maxrss. (On Linux ru_maxrss survives exec: a child started by a parent
    that held 2 GB reports 2 GB. VmHWM belongs to the process's own memory.)"""
    kib = _status_kib("VmHWM")
    if kib is not None:
        return kib * 1024
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak) if sys.platform == "darwin" else int(peak) * 1024  # Linux: KiB


# -- output -------------------------------------------------------------------------------------
def _num(value: Any) -> str:
    if value is None:
        return "-"
    value = float(value)
    if value.is_integer() and abs(value) < 1e12:
        return f"{int(value):d}"
    if 1e4 <= abs(value) < 1e12:
        return f"{value:.0f}"
    return f"{value:.4g}"


def format_table(rows: list[dict[str, Any]]) -> str:
    heads = ("section", "benchmark", "particles", "metric", "median", "min", "max", "unit", "runs", "note")
    cells = [[r["section"], r["benchmark"], _num(r["particles"]) if r["particles"] is not None else "",
              r["metric"], _num(r["median"]), _num(r["min"]), _num(r["max"]), r["unit"], str(r["runs"]),
              r["note"]] for r in rows]
    widths = [max([len(h)] + [len(c[i]) for c in cells]) for i, h in enumerate(heads[:-1])]
    right = {2, 4, 5, 6, 8}

    def line(values):
        out = [v.rjust(w) if i in right else v.ljust(w) for i, (v, w) in enumerate(zip(values, widths))]
        return "  ".join(out + [values[-1]]).rstrip()

    text = [line(heads), "  ".join("-" * w for w in widths) + "  ----"]
    text += [line(c) for c in cells]
    return "\n".join(text)


def write_json(path: Path, document: dict[str, Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(_clean(document), indent=1, allow_nan=False, default=_json_default) + "\n")
    os.replace(tmp, path)
    return path


def _clean(obj):
    """NaN and infinity as null (JSON has neither)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def _json_default(obj):
    try:
        import numpy
        if isinstance(obj, numpy.generic):
            return obj.item()
    except ImportError:
        pass
    return str(obj)
