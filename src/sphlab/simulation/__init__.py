"""The time loop and its parts: :class:`Simulation` (the loop, :mod:`.loop`), its callbacks and
their schedules (:mod:`.callbacks`; the run's own: :mod:`.parts`), the set-up checks
(:mod:`.setup`), the clock (:mod:`.clock`), the divergence guard (:mod:`.guard`, :mod:`.replay`),
checkpoints (:mod:`.checkpoints`), signals (:mod:`.signals`) and the errors that stop a run
(:mod:`.errors`).
Nothing here imports figures, reports or validation: the layer above gives a run its outputs
(:mod:`sphlab.runner`)."""

from ..io.run_folder import OutputError, default_run_dir, prepare_run_dir
from .callbacks import AtEnd, EveryCall, TimeInterval, WallTimeInterval
from .errors import Diverged, Interrupted, WriteError
from .loop import Result, Simulation
from .parts import snapshot_count

__all__ = ["AtEnd", "Diverged", "EveryCall", "Interrupted", "OutputError", "Result", "Simulation", "TimeInterval",
           "WallTimeInterval", "WriteError", "default_run_dir", "prepare_run_dir", "snapshot_count"]
