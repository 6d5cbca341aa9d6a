"""Checkpoints: the restart file of a run between two compiled calls (the particles, the
scheme's own state and the loop's clock and events), and the rebuilding of that state when the
run is resumed (``sphlab resume``)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ..io.checkpoint import checkpoint_path, write_checkpoint
from .replay import scheme_arrays

LOOP_KEYS = ("t", "steps", "next_checkpoint", "checkpoint_index", "compile_s")
"""The loop's counters a checkpoint holds (with the events', the clock's, the snapshot number, the
warnings and the wall times)."""
EVENT_KEYS = ("n_out", "next_output", "next_probe")  # of sim.events
CLOCK_KEYS = ("anchor_t", "anchor_steps")  # of sim.clock


def loop_state(sim) -> dict[str, Any]:
    return {
        "t": sim.t, "steps": sim.steps, "snapshot_index": sim.snapshots.index,
        "n_out": sim.events.n_out, "next_output": sim.events.next_output, "next_probe": sim.events.next_probe,
        "next_checkpoint": sim.next_checkpoint, "checkpoint_index": sim.checkpoint_index,
        "anchor_t": sim.clock.anchor_t, "anchor_steps": sim.clock.anchor_steps,
        "probe_data": sim.probes.state(), "warnings": sim.warnings,
        "scheme": sim.scheme.checkpoint_state(), "scheme_arrays": scheme_arrays(sim.scheme),
        "compile_s": sim.compile_s,
        "wall_s": sim.wall_s_before + (time.perf_counter() - sim.wall_start),
        "stepping_s": sim.stepping_s_before + (time.perf_counter() - sim.stepping_start),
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
    scalars, the probe series and the loop's counters."""
    path, arrays, state = sim.resume_from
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
    for owner, keys in ((sim, LOOP_KEYS), (sim.events, EVENT_KEYS), (sim.clock, CLOCK_KEYS)):
        for key in keys:
            setattr(owner, key, state[key])
    sim.snapshots.index = state["snapshot_index"]
    sim.probes.restore(state["probe_data"])
    sim.warnings = list(state.get("warnings", []))
    sim.wall_s_before = float(state.get("wall_s", 0.0))
    sim.stepping_s_before = float(state.get("stepping_s", 0.0))
    sim.checkpoint_path = path
    if sim.checkpoint_schedule.every > 0:  # the interval may only be read now
        sim.next_checkpoint = sim.checkpoint_schedule.after(sim.t)
    sim.log(f"resuming {sim.run_dir} from {path.name}: step {sim.steps}, t = {sim.t:.6g} s")
    return []

