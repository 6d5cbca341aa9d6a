"""sphlab beside PySPH on SPHERIC Test 2, the 3D dam break against a box: PySPH's own example
(``pysph.examples.dam_break_3d``, as it ships: its WCSPH scheme, EPEC integrator, Wendland
quintic kernel at h = 1.3 dx, alpha = 0.25, one layer of wall particles, its adaptive step) and
sphlab's ``dambreak3d`` case (its defaults), at the same particle spacing, for the same short
simulated time. Part of the ``peers`` section (PySPH is the ``peers`` extra).

Each code runs as its user runs it; the set-ups differ (kernel, support, wall model and layers,
artificial viscosity, integrator and CFL number: both are printed), so the figure compared is
the solver time for the same simulated time (PySPH: ``app.solver.solve()`` after
``app.setup()``; sphlab: ``summary["stepping_s"]``, its 1 ms probes of the twelve gauges
included), and the step counts beside it. One untimed warm-up run of each first fills the compile
caches; then the two alternate, ``--repeat`` runs each, each in a fresh process.

A worker runs one code once: ``python -m benchmarks.peers3d {pysph,sphlab} --dx DX --t-end T
--out DIR --result FILE``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from .common import log, make_row
from .peers import DEFAULT_THREADS

DX = 0.04  # m
T_END = 0.1  # s of simulated time: the water has not reached the box yet; every particle moves
WARM_T_END = 2e-3


def run_sphlab(dx: float, t_end: float, out: Path) -> dict[str, Any]:
    import sphlab
    case = sphlab.load_case("dambreak3d", overrides={"geometry.dx": dx, "time.t_end": t_end, "output.plots": False,
                                                     "output.vtk": False, "output.every": 1e3})
    summary = sphlab.run(case, out=out).summary
    return {"code": "sphlab", "version": sphlab.__version__, "solver_s": summary["stepping_s"],
            "steps": summary["steps"], "status": summary.get("status"), "particles": summary["particles"]}


def run_pysph(dx: float, t_end: float, out: Path) -> dict[str, Any]:
    import numpy as np
    import pysph
    from pysph.examples.dam_break_3d import DamBreak3D

    app = DamBreak3D(fname="dam_break_3d", output_dir=str(out))
    t0 = time.perf_counter()
    app.setup(["--openmp", "--dx", repr(dx), "--tf", repr(t_end), "-d", str(out), "--disable-output", "-q",
               "--pfreq", str(10 ** 9)])
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    app.solver.solve(show_progress=False)
    solver_s = time.perf_counter() - t0
    counts = {pa.name: int(pa.get_number_of_particles()) for pa in app.particles}
    finite = all(bool(np.all(np.isfinite(pa.x))) for pa in app.particles)
    return {"code": "pysph", "version": getattr(pysph, "__version__", "unknown"), "solver_s": solver_s,
            "setup_s": setup_s, "steps": int(app.solver.count), "t": float(app.solver.t),
            "status": "ok" if finite else "non-finite state", "particles": counts}


def run(args, run_worker) -> tuple[list[dict[str, Any]], list[str]]:
    """The section's 3D part; ``run_worker`` (:func:`benchmarks.peers.run_worker`) runs one worker
    in a fresh process."""
    threads = args.threads or DEFAULT_THREADS
    t_end = args.case_t_end or T_END
    extra = ["--dx", repr(DX)]
    runs: dict[str, list[dict[str, Any]]] = {"pysph": [], "sphlab": []}
    with tempfile.TemporaryDirectory(prefix="sphlab-bench-peers3d-") as tmp:
        tmp = Path(tmp)
        for code in ("pysph", "sphlab"):
            log(f"peers: 3D {code} warm-up run (fills the compile cache; untimed)")
            run_worker(code, WARM_T_END, tmp, threads, "warm-up-3d", module="benchmarks.peers3d", extra=extra)
        for k in range(args.repeat):
            for code in ("pysph", "sphlab"):
                log(f"peers: 3D {code}, run {k + 1}/{args.repeat}")
                runs[code].append(run_worker(code, t_end, tmp, threads, f"run-3d-{k}", module="benchmarks.peers3d",
                                             extra=extra))
    py, sl = runs["pysph"], runs["sphlab"]
    notes = [f"peers: 3D: SPHERIC Test 2 at dx = {DX:g} m to t = {t_end:g} s, {threads} threads; PySPH's own "
             f"dam_break_3d example (WCSPH, EPEC, Wendland quintic h = 1.3 dx, alpha 0.25, one wall layer: "
             f"{py[0]['particles']}); sphlab's dambreak3d defaults (predictor-corrector, quintic spline h = dx, "
             f"alpha 0.02, three Adami layers: {sl[0]['particles']})"]
    notes += [f"peers: WARNING 3D {r['code']}: {r['status']}" for r in py + sl if r.get("status") != "ok"]
    rows = []
    for code, rs in (("pysph", py), ("sphlab", sl)):
        name = f"dambreak3d {'PySPH' if code == 'pysph' else 'sphlab'} {rs[0]['version']}"
        n = sum(rs[0]["particles"].values())
        rows.append(make_row("peers", name, "solver time", "s", [r["solver_s"] for r in rs], particles=n,
                             note=f"{t_end:g} s simulated"))
        rows.append(make_row("peers", name, "steps", "", [r["steps"] for r in rs], particles=n))
    rows.append(make_row("peers", "3D PySPH / sphlab", "solver time ratio", "x",
                         [a["solver_s"] / b["solver_s"] for a, b in zip(py, sl)],
                         note="> 1: sphlab is faster, same simulated time (runs taken side by side)"))
    return rows, notes


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.peers3d", description=__doc__.splitlines()[0])
    p.add_argument("code", choices=("pysph", "sphlab"))
    p.add_argument("--dx", type=float, default=DX)
    p.add_argument("--t-end", type=float, default=T_END)
    p.add_argument("--out", required=True)
    p.add_argument("--result", required=True)
    args = p.parse_args(argv)
    worker = run_pysph if args.code == "pysph" else run_sphlab
    result = worker(args.dx, args.t_end, Path(args.out))
    Path(args.result).write_text(json.dumps(result, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
