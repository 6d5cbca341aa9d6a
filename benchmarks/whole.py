"""The default dam break as a user runs it: ``sphlab run dambreak`` in a fresh process, with its
default outputs (snapshots, ParaView files, figures, animation, report), on a warm cache (one
untimed run first loads or compiles the kernels). Reported per run:

* ``solver (stepping)``: ``stepping_s`` of the summary: the compiled time loop and the snapshots'
  writes it waits for;
* ``solver (wall)``: ``wall_s``: the run's set-up (kernel load, first snapshot) and the loop;
* ``to the result``: from launching the command to its first line on stdout, the result (steps,
  wall time, metrics), printed once the summary is written and before the figures and report;
* ``whole command``: to its exit, every output made;
* ``whole / stepping`` and ``whole / wall``: the ratios, run by run.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from .common import log, make_row

COMMAND = ["run", "dambreak", "--quiet"]


def run_once(run_dir: Path, timeout: float = 1800.0) -> dict[str, float]:
    """One ``sphlab run dambreak`` (``python -m sphlab.cli``, the command's entry point); its timings (s)."""
    cmd = [sys.executable, "-m", "sphlab.cli", *COMMAND, "-o", str(run_dir)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first_line = proc.stdout.readline()
    to_result = time.perf_counter() - t0
    try:
        rest, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    whole = time.perf_counter() - t0
    if proc.returncode != 0 or not first_line:
        tail = (err or rest or "no output").strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"`sphlab {' '.join(COMMAND)}` failed ({proc.returncode}): {tail[0]}")
    summary = json.loads((run_dir / "summary.json").read_text())
    return {"stepping_s": summary["stepping_s"], "wall_s": summary["wall_s"], "to_result_s": to_result,
            "whole_s": whole, "steps": summary["steps"]}


def run(args) -> list[dict[str, Any]]:
    runs: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory(prefix="sphlab-bench-run-") as tmp:
        tmp = Path(tmp)
        log("whole: warm-up (loads, or compiles, the kernels)")
        run_once(tmp / "warm-up")
        for k in range(args.repeat):
            log(f"whole: {k + 1}/{args.repeat}")
            runs.append(run_once(tmp / f"run-{k}"))
    note = f"`sphlab {' '.join(COMMAND)}` ({runs[0]['steps']} steps) in a fresh process, warm cache, default outputs"
    rows = [make_row("whole", "dam break", "solver (stepping)", "s", [r["stepping_s"] for r in runs], note=note),
            make_row("whole", "dam break", "solver (wall)", "s", [r["wall_s"] for r in runs],
                     note="set-up (kernel load, first snapshot) and the loop"),
            make_row("whole", "dam break", "to the result", "s", [r["to_result_s"] for r in runs],
                     note="launch to the first line on stdout (printed before the figures and report)"),
            make_row("whole", "dam break", "whole command", "s", [r["whole_s"] for r in runs],
                     note="to exit, every output made"),
            make_row("whole", "dam break", "whole / stepping", "x", [r["whole_s"] / r["stepping_s"] for r in runs]),
            make_row("whole", "dam break", "whole / wall", "x", [r["whole_s"] / r["wall_s"] for r in runs])]
    return rows
