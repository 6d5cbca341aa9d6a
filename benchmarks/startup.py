"""JIT compile time on a cold cache and start-up time on a warm one.

Each measurement is a fresh process running the command line

    sphlab run dambreak --set time.t_end=1e-4 -o DIR --quiet

(a few time steps). *Cold*: ``SPHLAB_CACHE_DIR`` points to a new, empty folder, so every kernel
the run needs is compiled; *warm*: the same command again with the same folder, so the compiled
kernels are loaded from it. Reported per run:

* ``to first step``: from launching the process to the end of the first call into the compiled
  time loop: the mtime of the first snapshot minus the launch time (the output thread writes the
  t = 0 snapshot as soon as that call has returned, see ``sphlab.io.background``);
* ``first call``: ``first_call_s`` itself (compiling or loading the kernels, plus the steps);
* ``command``: the whole command, to its exit (it also draws the case's figures and writes VTK);
* ``import sphlab``: ``python -c "import sphlab"`` alone (warm interpreter caches).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from .common import log, make_row

COMMAND = ["run", "dambreak", "--set", "time.t_end=1e-4"]


def _env(cache_dir: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["SPHLAB_CACHE_DIR"] = str(cache_dir)
    env.pop("NUMBA_CACHE_DIR", None)  # it would override SPHLAB_CACHE_DIR
    env.pop("NUMBA_DISABLE_JIT", None)
    return env


def run_command(cache_dir: Path, run_dir: Path, timeout: float = 1800.0) -> dict[str, Any]:
    """Run the command once; its timings (s)."""
    cmd = [sys.executable, "-m", "sphlab.cli", *COMMAND, "-o", str(run_dir), "--quiet"]
    launched = time.time()
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=_env(cache_dir), capture_output=True, text=True, timeout=timeout)
    command_s = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"`sphlab {' '.join(COMMAND)}` failed ({proc.returncode}): {tail[0]}")
    summary = json.loads((run_dir / "summary.json").read_text())
    first = run_dir / "snapshots" / "snapshot_0000.h5"
    to_first = first.stat().st_mtime - launched if first.exists() else None
    return {"command_s": command_s, "first_call_s": summary["first_call_s"], "wall_s": summary["wall_s"],
            "to_first_step_s": to_first, "steps": summary["steps"]}


def import_time(cache_dir: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import sphlab"], env=_env(cache_dir), check=True, timeout=600)
    return time.perf_counter() - t0


def run(args) -> list[dict[str, Any]]:
    cold: list[dict[str, Any]] = []
    warm: list[dict[str, Any]] = []
    imports: list[float] = []
    invalid = 0
    with tempfile.TemporaryDirectory(prefix="sphlab-bench-startup-") as tmp:
        tmp = Path(tmp)
        for k in range(args.repeat):
            cache = tmp / f"cache-{k}"
            cache.mkdir()
            log(f"compile: cold run {k + 1}/{args.repeat} (compiles every kernel the run needs)")
            cold.append(run_command(cache, tmp / f"cold-{k}"))
            log(f"compile: warm run {k + 1}/{args.repeat}")
            result = run_command(cache, tmp / f"warm-{k}")
            # the cache folder is named after a hash of the package's sources: a second folder
            # means a source file changed between the two runs and the warm run compiled afresh
            if len([d for d in cache.iterdir() if d.is_dir()]) > 1:
                log("compile: WARNING a package source changed during the measurement; warm run discarded")
                invalid += 1
            else:
                warm.append(result)
            imports.append(import_time(cache))
    rows = []
    cmd = "sphlab " + " ".join(COMMAND)
    for label, runs in (("cold cache", cold), ("warm cache", warm)):
        bench = f"{label}"
        steps = runs[0]["steps"] if runs else 0
        note = f"`{cmd}` ({steps} steps) in a fresh process"
        if label == "warm cache" and invalid:
            note += f"; {invalid} run(s) discarded: sources changed during the measurement"
        rows.append(make_row("compile", bench, "to first step", "s", [r["to_first_step_s"] for r in runs],
                             note=note))
        rows.append(make_row("compile", bench, "first call (JIT or load + steps)", "s",
                             [r["first_call_s"] for r in runs], note="summary.json first_call_s"))
        rows.append(make_row("compile", bench, "whole command", "s", [r["command_s"] for r in runs],
                             note="to exit, with figures and VTK"))
    rows.append(make_row("compile", "import sphlab", "import time", "s", imports,
                         note="python -c 'import sphlab', process start to exit"))
    return rows
