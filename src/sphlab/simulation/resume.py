"""Continuing a run: the checks that a run folder can be resumed."""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..cases import Case, load_case
from ..config import CaseError
from ..io.checkpoint import CheckpointError, latest_checkpoint


def checkpoint_to_resume(run_dir: Path) -> tuple[Case, tuple]:
    """The case of the run folder and its newest checkpoint (path, arrays, state). Raises
    CaseError when the folder is not a run folder, has no usable checkpoint, or its case.toml no
    longer matches the checkpoint."""
    if not (run_dir / "case.toml").is_file():
        raise CaseError(f"{run_dir} is not a run folder (no case.toml in it)")
    case = load_case(run_dir / "case.toml")
    try:
        found = latest_checkpoint(run_dir)
    except CheckpointError as exc:
        raise CaseError(f"cannot resume: {exc}") from None
    if found is None:
        raise CaseError(f"{run_dir} has no checkpoint to resume from (see output.checkpoint_every)")
    path, arrays, state, case_toml = found
    try:
        same = tomllib.loads(case_toml) == tomllib.loads(case.to_toml())
    except tomllib.TOMLDecodeError:
        same = False
    if not same:
        raise CaseError(f"{run_dir}/case.toml differs from the case of checkpoint {path.name}; "
                        f"resume needs the case the run started with")
    if set(arrays) != set(case.particles.arrays()) or len(arrays["x"]) != case.particles.n:
        raise CaseError(f"checkpoint {path} does not match the particles of {run_dir}/case.toml")
    return case, (path, arrays, state)

