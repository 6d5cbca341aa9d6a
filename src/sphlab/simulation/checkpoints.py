"""Checkpoints: the restart file of a run between two compiled calls (the particles, the
scheme's own state, and each part of the loop's own: the clock, the snapshots, the callbacks), and the rebuilding of that state when the
run is resumed (``sphlab resume``)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ..config import CaseError
from ..io.checkpoint import checkpoint_path, write_checkpoint
from .replay import scheme_arrays


def loop_state(sim) -> dict[str, Any]:
    """What a checkpoint holds beside the particles: the loop's own counters, then each part's
    state as the part gives it (the clock, the snapshots, the callbacks and their schedules, the
    scheme)."""
    return {
        "t": sim.t, "steps": sim.steps, "checkpoint_index": sim.checkpoint_index, "compile_s": sim.compile_s,
        "warnings": sim.warnings,
        "wall_s": sim.wall_s_before + (time.perf_counter() - sim.wall_start),
        "stepping_s": sim.stepping_s_before + (time.perf_counter() - sim.stepping_start),
        "clock": sim.clock.state(), "snapshots": sim.snapshots.state(), "callbacks": sim.callbacks.state(),
        "scheme": sim.scheme.checkpoint_state(), "scheme_arrays": scheme_arrays(sim.scheme),
    }


def write(sim) -> Path:
    """Write a restart file of the current state (between two compiled calls), once every
    snapshot before it is on disk."""
    sim.snapshots.wait_snapshots()
    target = checkpoint_path(sim.run_dir, sim.checkpoint_index)
    with sim._writing(target):
        path = write_checkpoint(sim.run_dir, sim.checkpoint_index, sim.particles.arrays(),
                                loop_state(sim), case_toml=sim.case.to_toml())
    sim.checkpoint_index += 1
    sim.checkpoint_path = path
    return path


def restore(sim) -> list[str]:
    """Rebuild the state of the checkpoint: the case's probes start from the initial state
    (as in the first session), then the particles, the scheme's derived structures and its
    state, and each part of the loop from its own state."""
    path, arrays, state = sim.resume_from
    if "callbacks" not in state:
        raise CaseError(f"checkpoint {path} was written by an earlier sphlab version; resume it with that version, "
                        f"or run the case again")
    sim.case.definition.on_start(sim)  # sees the initial particles, like the first session
    for name, arr in arrays.items():
        current = getattr(sim.particles, name)
        if current.shape == arr.shape:
            current[...] = arr
        else:
            setattr(sim.particles, name, np.array(arr, dtype=current.dtype))
    sim.scheme.prepare(sim.particles)  # cell lists, neighbour lists, work arrays
    sim.setup_dt()
    sim.scheme.restore_state(state["scheme"])
    sim.scheme.restore_arrays(state.get("scheme_arrays", {}))
    sim.t, sim.steps = float(state["t"]), int(state["steps"])
    sim.checkpoint_index, sim.compile_s = int(state["checkpoint_index"]), float(state["compile_s"])
    sim.warnings = list(state.get("warnings", []))
    sim.wall_s_before = float(state.get("wall_s", 0.0))
    sim.stepping_s_before = float(state.get("stepping_s", 0.0))
    sim.clock.restore(state["clock"])
    sim.snapshots.restore(state["snapshots"])
    sim.callbacks.restore(state["callbacks"])
    if "checkpoints" in sim.callbacks:  # the next checkpoint after now (its interval is read again)
        sim.callbacks["checkpoints"].schedule.passed(sim)
    sim.checkpoint_path = path
    sim.log(f"resuming {sim.run_dir} from {path.name}: step {sim.steps}, t = {sim.t:.6g} s")
    return []
