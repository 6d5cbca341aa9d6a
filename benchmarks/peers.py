"""sphlab beside a peer code: PySPH's weakly compressible SPH on sphlab's default dam break, and
PySPH's own 3D dam break beside sphlab's (:mod:`benchmarks.peers3d`).

PySPH (https://pysph.readthedocs.io) is an optional extra (``pip install -e ".[peers]"``, which
builds PySPH 1.0b2 from source with a C compiler); without it the section says so in one line
and is skipped.

Both codes run the same problem: the particles of sphlab's default dam break
(``sphlab.load_case("dambreak")``: the 0.114 m square column, 35 x 35 fluid particles at
dx = 3.26 mm, three layers of dummy wall particles around a tank with a 0.8 m floor), with
exactly sphlab's positions, masses and densities handed to PySPH, and the same physical
constants read from sphlab's case: h = 1.3 dx, the cubic spline (support 2h), the Tait equation
of state with sphlab's B (c0 = sqrt(gamma B / rho0)) and gamma, rho0, Monaghan's artificial
viscosity alpha and beta, the laminar viscosity nu, gravity, the end time t_end = 0.3 s.

PySPH runs its ``WCSPHScheme`` (the scheme of its own ``dam_break_2d`` example) with its
predictor-corrector ``PECIntegrator`` (one evaluation per step), its own adaptive time step at
CFL 0.3 (as in its dam break), OpenMP (``--openmp``), no output files (``--disable-output``,
into a temporary folder). sphlab runs its default dam break as a user runs it (``sphlab.run``,
its default integrator and CFL step), snapshots only at the start and the end, no figures, no
VTK. Where the two set-ups differ (PySPH's scheme has no counterpart of some of sphlab's
default models), the section prints it:

* density diffusion: sphlab's default has delta-SPH density diffusion (Fourtakas et al. 2019,
  delta = 0.1); PySPH's ``WCSPHScheme`` runs without it (its ``delta_sph`` option is another
  model, Marrone et al. 2011, with a kernel-gradient correction pass and its own viscous terms;
  PySPH's dam break does not use it);
* walls: sphlab's dummy particles take the Adami et al. (2012) pressure, extrapolated from the
  fluid; PySPH's scheme integrates the wall particles' density by continuity from the fluid and
  takes the pressure of the Tait equation with the density held at rho0 or above (the
  Hughes & Graham correction, ``hg_correction=True``, as in its dam break);
* the smoothing length stays fixed (``update_h=False``; PySPH's dam break updates it), and
  PySPH's XSPH position correction is switched off (``eps = 0``), as sphlab has none;
* time stepping: each code its own integrator and CFL number, so the step counts differ; both
  are printed.

Timed: the solver alone. PySPH: ``app.solver.solve()`` after ``app.setup()`` (which builds and
loads the generated code); sphlab: ``summary["stepping_s"]`` (whose first call loads the cached
kernels, a fraction of a second; a run whose sources changed after the warm-up, and so compiled,
is warmed up and run again). Each run is a fresh process, with
the same thread count for both (``--threads``, default 2: ``OMP_NUM_THREADS`` for PySPH,
``NUMBA_NUM_THREADS`` for sphlab). One untimed warm-up run of each first fills the compile
caches (PySPH's generated extension, sphlab's kernels); then the two codes alternate,
``--repeat`` runs each. Reported: both solver times, their ratio (PySPH time / sphlab time of the
runs taken side by side: above 1 means sphlab is faster), both step counts and time per step,
and both surge-front positions at t = 0.1 and 0.2 s (sphlab's definition, measured the same way
on both: the case's probes every 2.5 ms, interpolated), so that one sees they solve the same
problem.

A worker runs one code once: ``python -m benchmarks.peers {pysph,sphlab} --result FILE``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from .common import REPO_ROOT, log, make_row

PYSPH_PIN = "1.0b2"
PEER_CFL = 0.3  # PySPH's own dam break (its Solver's default)
DEFAULT_THREADS = 2
NO_OUTPUT = {"output.plots": False, "output.vtk": False, "output.every": 1.0e3}
FRONT_TIMES = (0.1, 0.2)
WARM_T_END = {"pysph": 1e-3, "sphlab": 1e-4}
RUN_TIMEOUT_S = 3600.0

DIFFERENCES = (
    "density diffusion: sphlab's Fourtakas form (delta = {delta:g}); PySPH's WCSPHScheme without "
    "delta-SPH (its delta_sph is another model, not used in its dam break)",
    "walls: sphlab's Adami pressure on the dummy particles; PySPH's continuity-integrated wall "
    "density with the Hughes & Graham correction (hg_correction, as in its dam break)",
    "integrators: sphlab's {integrator} at CFL {cfl:g}; PySPH's PECIntegrator at CFL 0.3 with its own "
    "adaptive step (step counts differ)",
)
MATCHED = "PySPH's dam-break settings changed to match sphlab: fixed h (update_h off), XSPH off (eps = 0)"


def pysph_version() -> str | None:
    """PySPH's version, or None when it is not installed."""
    if importlib.util.find_spec("pysph") is None:
        return None
    try:
        from importlib.metadata import version
        return version("pysph")
    except Exception:
        return "unknown"


# -- the workers: one code, one run, in this process ---------------------------------------------
def _sphlab_case(t_end: float | None):
    import sphlab
    overrides = dict(NO_OUTPUT)
    if t_end:
        overrides["time.t_end"] = t_end
    return sphlab.load_case("dambreak", overrides=overrides)


def _front_at(front: list[tuple[float, float]], t: float) -> float | None:
    """The front at time t, interpolated between probes (as sphlab's dam break reports it)."""
    import numpy as np
    if not front or front[-1][0] < t - 1e-12:
        return None
    ts, xs = np.array(front).T
    return float(np.interp(t, ts, xs))


def run_sphlab(t_end: float | None, out: Path) -> dict[str, Any]:
    import sphlab
    try:
        from sphlab import _jit
        cached = bool(_jit.is_cached())  # False: the kernels are compiled inside the timed run
    except (ImportError, AttributeError):
        cached = None
    case = _sphlab_case(t_end)
    summary = sphlab.run(case, out=out).summary
    metrics = summary.get("metrics", {})
    return {"code": "sphlab", "version": sphlab.__version__, "solver_s": summary["stepping_s"],
            "wall_s": summary["wall_s"], "first_call_s": summary.get("first_call_s"), "cached": cached,
            "steps": summary["steps"], "t": summary.get("t_end"),
            "status": summary.get("status"), "particles": summary["particles"],
            "fronts": {f"{t:g}": metrics.get(f"front_at_{t:g}") for t in FRONT_TIMES},
            "integrator": case.params["time.integrator"], "cfl": case.params["time.cfl"]}


def pysph_settings(case) -> dict[str, Any]:
    """The PySPH constants, read from sphlab's dam-break case."""
    params, prm, info = case.params, case.scheme.params, case.info
    return {"dx": info["dx"], "h": prm.h, "hdx": prm.h / info["dx"], "rho0": prm.rho0, "c0": prm.c0,
            "B": prm.b, "gamma": prm.gamma, "alpha": prm.alpha, "beta": prm.beta,
            "nu": params["physics.nu"], "gravity": params["physics.gravity"], "t_end": case.t_end,
            "cfl": PEER_CFL, "kernel": info["kernel"]}


def run_pysph(t_end: float | None, out: Path) -> dict[str, Any]:
    import numpy as np
    from pysph.base.kernels import CubicSpline
    from pysph.base.utils import get_particle_array_wcsph
    from pysph.solver.application import Application
    from pysph.sph.basic_equations import XSPHCorrection
    from pysph.sph.integrator import PECIntegrator
    from pysph.sph.scheme import WCSPHScheme

    from sphlab.cases.dambreak import CASE as DAMBREAK
    from sphlab.cases.dambreak.case import surge_front
    from sphlab.particles import FLUID

    case = _sphlab_case(t_end)
    s = pysph_settings(case)
    if s["kernel"] != "cubic_spline":
        raise RuntimeError(f"sphlab's dam break uses the {s['kernel']} kernel; "
                           "the peer set-up expects the cubic spline")
    p = case.particles
    fluid = p.kind == FLUID
    dx, h = s["dx"], s["h"]
    probe_every = DAMBREAK.probe_every
    front: list[tuple[float, float]] = []

    def arrays(mask, name):
        return get_particle_array_wcsph(name=name, x=p.x[mask, 0].copy(), y=p.x[mask, 1].copy(),
                                        m=p.m[mask].copy(), rho=p.rho[mask].copy(), h=h)

    class PeerDamBreak(Application):
        def create_scheme(self):
            return WCSPHScheme(["fluid"], ["boundary"], dim=2, rho0=s["rho0"], c0=s["c0"], h0=h, hdx=s["hdx"],
                               gamma=s["gamma"], gy=-s["gravity"], alpha=s["alpha"], beta=s["beta"],
                               nu=s["nu"], hg_correction=True, update_h=False, delta_sph=False)

        def configure_scheme(self):
            self.scheme.configure_solver(kernel=CubicSpline(dim=2), integrator_cls=PECIntegrator,
                                         tf=s["t_end"], dt=PEER_CFL * h / s["c0"], adaptive_timestep=True,
                                         cfl=PEER_CFL, fixed_h=True, pfreq=10 ** 9)

        def create_equations(self):
            equations = self.scheme.get_equations()
            for group in equations:
                for eq in group.equations:
                    if isinstance(eq, XSPHCorrection):
                        eq.eps = 0.0  # positions move with the particle velocity, as in sphlab
            return equations

        def create_particles(self):
            pas = [arrays(fluid, "fluid"), arrays(~fluid, "boundary")]
            self.scheme.setup_properties(pas)
            return pas

        def probe(self, t):
            pa = self.particles[0]
            floor = pa.y < 2.0 * dx
            front.append((t, surge_front(pa.x[floor], dx)))

        def post_step(self, solver):
            t = solver.t + solver.dt  # called before the solver advances its clock
            if t >= self._next_probe - 1e-12:
                self.probe(t)
                self._next_probe += probe_every

    app = PeerDamBreak(fname="dambreak_peer", output_dir=str(out))
    argv = ["--openmp", "-d", str(out), "--disable-output", "-q", "--pfreq", str(10 ** 9)]
    t0 = time.perf_counter()
    app.setup(argv)
    setup_s = time.perf_counter() - t0
    app._next_probe = probe_every
    app.probe(0.0)
    t0 = time.perf_counter()
    app.solver.solve(show_progress=False)
    solver_s = time.perf_counter() - t0
    pa = app.particles[0]
    finite = bool(np.all(np.isfinite(pa.x)) and np.all(np.isfinite(pa.y)) and np.all(np.isfinite(pa.rho)))
    import pysph
    return {"code": "pysph", "version": getattr(pysph, "__version__", pysph_version()), "solver_s": solver_s,
            "setup_s": setup_s, "steps": int(app.solver.count), "t": float(app.solver.t),
            "status": "ok" if finite else "non-finite state",
            "particles": {"fluid": int(fluid.sum()), "boundary": int((~fluid).sum())},
            "fronts": {f"{t:g}": _front_at(front, t) for t in FRONT_TIMES}, "settings": s,
            "threads": os.environ.get("OMP_NUM_THREADS")}


# -- the section: fresh processes, alternating ---------------------------------------------------
def _env(threads: int) -> dict[str, str]:
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = str(threads)
    env["NUMBA_NUM_THREADS"] = str(threads)
    env.pop("NUMBA_DISABLE_JIT", None)
    return env


def run_worker(code: str, t_end: float | None, tmp: Path, threads: int, label: str,
               module: str = "benchmarks.peers", extra=()) -> dict[str, Any]:
    """One run of one code in a fresh process (the worker of ``module``, with ``extra`` arguments);
    its result."""
    out = tmp / f"{code}-{label}"
    result = tmp / f"{code}-{label}.json"
    cmd = [sys.executable, "-m", module, code, *extra, "--out", str(out), "--result", str(result)]
    if t_end:
        cmd += ["--t-end", repr(t_end)]
    proc = subprocess.run(cmd, cwd=REPO_ROOT, env=_env(threads), capture_output=True, text=True,
                          timeout=RUN_TIMEOUT_S)
    shutil.rmtree(out, ignore_errors=True)
    if proc.returncode != 0 or not result.is_file():
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"{code} run failed ({proc.returncode}): {tail[0]}")
    return json.loads(result.read_text())


def timed_run(code: str, t_end: float | None, tmp: Path, threads: int, label: str) -> dict[str, Any]:
    """One timed run; a sphlab run whose kernels were not in the cache (its sources changed after
    the warm-up) is warmed up and run again, once."""
    result = run_worker(code, t_end, tmp, threads, label)
    if result.get("cached") is False:
        log(f"peers: {code}'s sources changed after the warm-up (it compiled in the timed run): "
            "warming up and running again")
        run_worker(code, WARM_T_END[code], tmp, threads, f"{label}-warm-up")
        result = run_worker(code, t_end, tmp, threads, label)
        if result.get("cached") is False:
            result["status"] = "compiled inside the timed run (its sources keep changing)"
    return result


def _m(value) -> str:
    return "-" if value is None else f"{value:.4f} m"


def run(args) -> tuple[list[dict[str, Any]], list[str]]:
    version = pysph_version()
    if version is None:
        return [], [f"peers: skipped: PySPH is not installed (pip install -e \".[peers]\" installs PySPH {PYSPH_PIN})"]
    threads = args.threads or DEFAULT_THREADS
    t_end = args.case_t_end or None
    case = _sphlab_case(t_end)
    settings = pysph_settings(case)
    integrator, cfl = case.params["time.integrator"], case.params["time.cfl"]
    diffusion = case.params["physics.density_diffusion"] != "none"
    delta = case.params["physics.density_diffusion_delta"] if diffusion else 0.0
    notes = [f"peers: differs: {d.format(delta=delta, integrator=integrator, cfl=cfl)}" for d in DIFFERENCES]
    notes.append(f"peers: {MATCHED}")
    if version != PYSPH_PIN:
        notes.append(f"peers: PySPH {version} installed; the set-up was written for {PYSPH_PIN}")
    if t_end:
        notes.append(f"peers: SHORTENED to t = {t_end:g} s (not the case's {_sphlab_case(None).t_end:g} s)")
    counts = case.particles.counts()
    n = case.particles.n
    same = (f"same particles: {counts['fluid']} fluid + {n - counts['fluid']} wall, "
            f"dx = {settings['dx'] * 1e3:.3g} mm, "
            f"h = {settings['hdx']:.2g} dx, B = {settings['B']:.3g} Pa (c0 = {settings['c0']:.4g} m/s), "
            f"gamma = {settings['gamma']:g}, alpha = {settings['alpha']:g}, beta = {settings['beta']:g}, "
            f"nu = {settings['nu']:g}, to t = {case.t_end:g} s; {threads} thread{'s' if threads != 1 else ''}")
    notes.insert(0, f"peers: {same}")
    runs: dict[str, list[dict[str, Any]]] = {"pysph": [], "sphlab": []}
    with tempfile.TemporaryDirectory(prefix="sphlab-bench-peers-") as tmp:
        tmp = Path(tmp)
        for code in ("pysph", "sphlab"):
            log(f"peers: {code} warm-up run (fills the compile cache; untimed)")
            run_worker(code, WARM_T_END[code], tmp, threads, "warm-up")
        for k in range(args.repeat):
            for code in ("pysph", "sphlab"):
                log(f"peers: {code}, run {k + 1}/{args.repeat}")
                runs[code].append(timed_run(code, t_end, tmp, threads, f"run-{k}"))
    py, sl = runs["pysph"], runs["sphlab"]
    bad = [f"{r['code']}: {r['status']}" for r in py + sl if r.get("status") != "ok"]
    notes += [f"peers: WARNING {b}" for b in bad]
    rows = []
    labels = {"pysph": f"dambreak PySPH {py[0]['version']}", "sphlab": f"dambreak sphlab {sl[0]['version']}"}
    first = statistics.median(r.get("first_call_s") or 0.0 for r in sl)
    setup = statistics.median(r.get("setup_s") or 0.0 for r in py)
    settings_note = {"pysph": f"WCSPHScheme, PECIntegrator, CFL {PEER_CFL:g}, OpenMP; solver.solve() alone "
                              f"(set-up, {setup:.2g} s, not counted)",
                     "sphlab": f"default case, {integrator}, CFL {cfl:g}; stepping_s (its first call, "
                               f"{first:.2g} s, loads the cached kernels)"}
    for code, rs in (("pysph", py), ("sphlab", sl)):
        name = labels[code]
        rows.append(make_row("peers", name, "solver time", "s", [r["solver_s"] for r in rs], particles=n,
                             note=settings_note[code]))
        rows.append(make_row("peers", name, "steps", "", [r["steps"] for r in rs], particles=n))
        rows.append(make_row("peers", name, "time per step", "ms",
                             [r["solver_s"] / max(r["steps"], 1) * 1e3 for r in rs], particles=n))
        for t in FRONT_TIMES:
            values = [r["fronts"][f"{t:g}"] for r in rs]
            rows.append(make_row("peers", name, f"surge front at t = {t:g} s", "m",
                                 [math.nan if v is None else v for v in values], particles=n,
                                 note="" if any(v is not None for v in values) else "not reached"))
    ratio = [a["solver_s"] / b["solver_s"] for a, b in zip(py, sl)]
    rows.append(make_row("peers", "PySPH / sphlab", "solver time ratio", "x", ratio, particles=n,
                         note="> 1: sphlab is faster (runs taken side by side)"))
    rows.append(make_row("peers", "PySPH / sphlab", "time per step ratio", "x",
                         [(a["solver_s"] / max(a["steps"], 1)) / (b["solver_s"] / max(b["steps"], 1))
                          for a, b in zip(py, sl)], particles=n, note="per own step; the step sizes differ"))
    for t in FRONT_TIMES:
        a, b = py[0]["fronts"][f"{t:g}"], sl[0]["fronts"][f"{t:g}"]
        apart = f" (apart {abs(a - b) / settings['dx']:.1f} dx)" if a is not None and b is not None else ""
        notes.append(f"peers: surge front at t = {t:g} s: PySPH {_m(a)}, sphlab {_m(b)}{apart}")
    from . import peers3d
    try:
        rows3d, notes3d = peers3d.run(args, run_worker)
    except RuntimeError as exc:  # the 2D rows stand without the 3D part
        rows3d, notes3d = [], [f"peers: WARNING 3D part failed: {exc}"]
    return rows + rows3d, notes + notes3d


def main(argv: list[str] | None = None) -> int:
    """The worker: run one code once and write its result as JSON."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.peers", description=__doc__.splitlines()[0])
    p.add_argument("code", choices=("pysph", "sphlab"))
    p.add_argument("--out", required=True, help="scratch folder for the run's files")
    p.add_argument("--result", required=True, help="JSON file for the result")
    p.add_argument("--t-end", type=float, default=None, help="end time (default: the case's)")
    args = p.parse_args(argv)
    worker = run_pysph if args.code == "pysph" else run_sphlab
    result = worker(args.t_end, Path(args.out))
    Path(args.result).write_text(json.dumps(result, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
