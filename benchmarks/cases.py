"""The paper's cases at the paper's settings, and at sphlab's defaults, run as a user runs them
(``sphlab.run``).

* plate: 90 x 90 particles to steady state, dt = 1e-5 s, both virtual-particle arrangements
  (``contour`` is the paper's), and the default (layered, dt at the stability limit);
* tank: 50 x 50 fluid particles in the paper's closed 636-particle frame, the paper's modified
  pressure, forward Euler, dt = 1e-4 s, for 5 s; and the default tank (5 s);
* dam break: both columns (height 0.114 and 0.228 m), the ``paper`` preset (36 x 36 and 36 x 71
  particles, semi-implicit Euler at dt = 1e-5 s, collision walls, CSPM) and the default
  ``modern`` preset, to 0.3 s.

Snapshots only at the start and the end (``output.every`` beyond the end time), no figures, no
VTK: the wall time is the solver's. Each case is first run for a few steps, untimed, to load the
compiled kernels. The paper's reported CPU times stand beside ours (its hardware is not ours).
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from .common import log, make_row

NO_OUTPUT = {"output.plots": False, "output.vtk": False, "output.every": 1.0e3}


def _hms(seconds: float) -> str:
    h, rest = divmod(int(round(seconds)), 3600)
    return f"{h} h {rest // 60} min" if h else f"{rest // 60} min {rest % 60} s"


PAPER_DAMBREAK_S = 2 * 3600 + 21 * 60  # 2 h 21 min, the 1296-particle dam break
PAPER_TANK_S = 6 * 3600 + 37 * 60  # 6 h 37 min

CASES: list[dict[str, Any]] = [
    {"name": "plate np90 contour", "case": "plate",
     "overrides": {"geometry.np": 90, "boundary.virtual": "contour", "time.dt": 1e-5}, "paper_s": None,
     "settings": "90 x 90, contour virtual particles (the paper's), dt 1e-5 s, to steady state"},
    {"name": "plate np90 layered", "case": "plate",
     "overrides": {"geometry.np": 90, "boundary.virtual": "layered", "time.dt": 1e-5}, "paper_s": None,
     "settings": "90 x 90, layered virtual particles, dt 1e-5 s, to steady state"},
    {"name": "plate np90 default", "case": "plate", "overrides": {"geometry.np": 90}, "paper_s": None,
     "settings": "90 x 90, the default (layered, dt at the stability limit), to steady state"},
    {"name": "tank 50x50", "case": "tank",
     "overrides": {"geometry.np": 50, "time.t_end": 5.0, "time.dt": 1e-4, "time.integrator": "euler",
                   "boundary.frame": "closed", "physics.pressure_form": "modified"},
     "paper_s": PAPER_TANK_S, "settings": "50 x 50, closed frame, modified pressure, Euler, dt 1e-4 s, 5 s"},
    {"name": "tank default", "case": "tank", "overrides": {}, "paper_s": None,
     "settings": "the default tank, 5 s (predictor-corrector, CFL step)"},
    {"name": "dambreak 0.114 paper", "case": "dambreak",
     "overrides": {"preset": "paper", "geometry.column_height": 0.114, "time.t_end": 0.3},
     "paper_s": PAPER_DAMBREAK_S, "settings": "paper preset, square column, 0.3 s"},
    {"name": "dambreak 0.228 paper", "case": "dambreak",
     "overrides": {"preset": "paper", "geometry.column_height": 0.228, "time.t_end": 0.3},
     "paper_s": None, "settings": "paper preset, column twice as high, 0.3 s"},
    {"name": "dambreak 0.114 modern", "case": "dambreak",
     "overrides": {"preset": "modern", "geometry.column_height": 0.114, "time.t_end": 0.3},
     "paper_s": PAPER_DAMBREAK_S, "settings": "default preset, square column, 0.3 s"},
    {"name": "dambreak 0.228 modern", "case": "dambreak",
     "overrides": {"preset": "modern", "geometry.column_height": 0.228, "time.t_end": 0.3},
     "paper_s": None, "settings": "default preset, column twice as high, 0.3 s"},
]


def selected(names: list[str] | None) -> list[dict[str, Any]]:
    """Cases whose name contains any of ``names`` (all when None)."""
    if not names:
        return CASES
    return [c for c in CASES if any(n.lower() in c["name"].lower() for n in names)]


def run(args) -> list[dict[str, Any]]:
    import sphlab
    from sphlab.simulation import Diverged

    rows = []
    cases = selected(args.cases)
    if not cases:
        log(f"cases: no case matches {args.cases}; names: {', '.join(c['name'] for c in CASES)}")
    tmp = Path(tempfile.mkdtemp(prefix="sphlab-bench-cases-"))
    try:
        for spec in cases:
            overrides = {**spec["overrides"], **NO_OUTPUT}
            settings = spec["settings"]
            if args.case_t_end:
                overrides["time.t_end"] = args.case_t_end
                settings += f"; SHORTENED to t = {args.case_t_end:g} s (not the paper's)"
            warm = {**overrides, "time.t_end": min(1e-4, overrides.get("time.t_end", 1e-4))}
            sphlab.run(sphlab.load_case(spec["case"], overrides=warm), out=tmp / "warm-up")
            samples: dict[str, list[float]] = {"stepping_s": [], "wall_s": [], "cpu_s": [], "steps": []}
            particles, status = None, "ok"
            for k in range(args.repeat):
                log(f"cases: {spec['name']}, run {k + 1}/{args.repeat}")
                case = sphlab.load_case(spec["case"], overrides=overrides)
                out = tmp / f"run-{k}"
                cpu0 = time.process_time()
                try:
                    summary = sphlab.run(case, out=out).summary
                except Diverged as exc:
                    status = f"diverged: {exc}"
                    log(f"cases: {spec['name']} {status}")
                    break
                finally:
                    cpu = time.process_time() - cpu0
                samples["cpu_s"].append(cpu)
                for key in ("stepping_s", "wall_s", "steps"):
                    samples[key].append(summary[key])
                particles = summary["particles"]
                shutil.rmtree(out, ignore_errors=True)
            n = sum(particles.values()) if particles else None
            parts = ", ".join(f"{v} {k}" for k, v in (particles or {}).items() if v)
            paper = (f"paper: {_hms(spec['paper_s'])} = {spec['paper_s']} s CPU" if spec["paper_s"]
                     else "paper: n/a")
            if status != "ok":
                paper += f"; {status[:80]}"
            steps = samples["steps"]
            per_step = [s / max(st, 1) * 1e3 for s, st in zip(samples["stepping_s"], steps)]
            name = spec["name"]
            rows.append(make_row("cases", name, "solver time (stepping_s)", "s", samples["stepping_s"],
                                 particles=n, note=paper))
            rows.append(make_row("cases", name, "wall time (wall_s)", "s", samples["wall_s"], particles=n,
                                 note=settings))
            rows.append(make_row("cases", name, "CPU time, all threads", "s", samples["cpu_s"], particles=n))
            rows.append(make_row("cases", name, "steps", "", steps, particles=n, note=parts))
            rows.append(make_row("cases", name, "time per step", "ms", per_step, particles=n))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return rows
