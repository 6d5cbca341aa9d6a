"""``summary.json`` of a run: what it was, how far it got, how long it took, its metrics."""

from __future__ import annotations

import time
from typing import Any

from .._version import __version__


def run_summary(sim, metrics: dict[str, Any]) -> dict[str, Any]:
    """The summary of the run ``sim`` (a :class:`~sphlab.simulation.Simulation`) as it stands,
    with the case's ``metrics``."""
    now = time.perf_counter()
    summary = {
        "case": sim.case.name,
        "sphlab_version": __version__,
        "particles": sim.particles.counts(),
        "steps": sim.steps,
        "t_end": sim.t,
        "wall_s": sim.wall_s_before + (now - sim.wall_start),
        "stepping_s": sim.stepping_s_before + ((sim.stepping_end or now) - sim.stepping_start),
        "first_call_s": sim.compile_s,
        "status": sim.status,
        "dt": sim.scheme.dt_used(),
        "dt_stability_limit": sim.dt_limit,
        "info": sim.case.info,
        "warnings": sim.warnings,
        "metrics": metrics,
    }
    if sim.status != "ok":
        summary["message"] = sim.message
    if sim.status == "interrupted" and sim.checkpoint_path is not None:
        summary["checkpoint"] = str(sim.checkpoint_path)
    if sim.status == "diverged" and sim.last_good_path is not None:
        summary["last_good"] = str(sim.last_good_path)
    return summary
