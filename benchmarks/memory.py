"""Peak memory (resident set size) per particle of the fluid step at 1e6 particles, in 2D and 3D.

Each measurement is a fresh process (``python -m benchmarks.memory N INTEGRATOR``) that first
takes one step of a small block (loading the compiled kernels), notes its resident set size,
then builds the dam-break-like block of :mod:`benchmarks.step` with about N particles and takes
one step. Reported: the peak RSS of the process (``getrusage`` ``ru_maxrss``), that peak per
particle, and the growth above the RSS before the block was built, per particle (the memory
the particles, the scheme's work arrays, the cell grid and the set-up temporaries need).
"""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

from .common import REPO_ROOT, log, make_row

DEFAULT_SIZE = 1_000_000


def child(n_target: int, integrator: str, dim: int = 2) -> dict[str, Any]:
    from .common import current_rss_bytes, peak_rss_bytes
    from .step import block_case, side_for

    small = block_case(10 if dim == 2 else 6, integrator, dim)
    small.scheme.prepare(small.particles)
    small.scheme.set_dt(small.scheme.stable_dt())
    small.scheme.advance(small.particles, 0.0, 1e9, 1)
    side = side_for(n_target, dim)
    del small
    rss_before = current_rss_bytes()
    peak_before = peak_rss_bytes()
    case = block_case(side, integrator, dim)
    rss_built = current_rss_bytes()
    scheme, particles = case.scheme, case.particles
    scheme.prepare(particles)
    scheme.set_dt(scheme.stable_dt())
    scheme.advance(particles, 0.0, 1e9, 1)
    return {"particles": particles.n, "fluid": particles.counts()["fluid"], "rss_before": rss_before,
            "peak_before": peak_before, "rss_built": rss_built, "rss_after": current_rss_bytes(),
            "peak": peak_rss_bytes()}


def measure(n_target: int, integrator: str, dim: int = 2, timeout: float = 1800.0) -> dict[str, Any]:
    proc = subprocess.run([sys.executable, "-m", "benchmarks.memory", str(n_target), integrator, str(dim)],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"memory child failed ({proc.returncode}): {tail[0]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run(args) -> list[dict[str, Any]]:
    rows = []
    for dim in args.dims:
        rows += run_dim(args, dim)
    return rows


def run_dim(args, dim: int) -> list[dict[str, Any]]:
    integrator = "predictor_corrector"  # the fluid cases' default (it keeps the step's start state too)
    runs = []
    for k in range(args.repeat):
        log(f"memory: {dim}D, N ~ {args.memory_size}, run {k + 1}/{args.repeat}")
        runs.append(measure(args.memory_size, integrator, dim))
    n = runs[0]["particles"]
    mib = 2 ** 20
    bench = "peak RSS" + (" 3D" if dim == 3 else "")
    note = f"{runs[0]['fluid']} fluid; {integrator}; one step in a fresh process"
    growth = [(r["peak"] - r["rss_before"]) / r["particles"] for r in runs if r["rss_before"] is not None]
    return [
        make_row("memory", bench, "peak RSS", "MiB", [r["peak"] / mib for r in runs], particles=n, note=note),
        make_row("memory", bench, "peak RSS per particle", "B", [r["peak"] / r["particles"] for r in runs],
                 particles=n, note="includes the interpreter, NumPy, Numba and the compiled code"),
        make_row("memory", bench, "growth per particle", "B", growth, particles=n,
                 note=f"peak minus the RSS before building the block "
                      f"({runs[0]['rss_before'] / mib:.0f} MiB)" if runs[0]["rss_before"] else ""),
    ]


if __name__ == "__main__":
    print(json.dumps(child(int(float(sys.argv[1])), sys.argv[2] if len(sys.argv) > 2 else "symplectic",
                           int(sys.argv[3]) if len(sys.argv) > 3 else 2)))
