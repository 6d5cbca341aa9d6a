"""The time loop and its parts: :class:`Simulation` (the loop, :mod:`.loop`), the set-up checks
(:mod:`.setup`), the clock (:mod:`.clock`), the divergence guard (:mod:`.guard`, :mod:`.replay`),
the schedules of events and checkpoints (:mod:`.schedules`), signals (:mod:`.signals`) and the errors that stop a run (:mod:`.errors`).
Nothing here imports figures, reports or validation: the layer above gives a run its outputs
(:mod:`sphlab.runner`)."""

from ..io.run_folder import OutputError, default_run_dir, prepare_run_dir
from .errors import Diverged, Interrupted, WriteError
from .loop import Result, Simulation
from .schedules import snapshot_count

__all__ = ["Diverged", "Interrupted", "OutputError", "Result", "Simulation", "WriteError", "default_run_dir",
           "prepare_run_dir", "snapshot_count"]
