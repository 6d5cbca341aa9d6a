"""How a case is shown: its own figures, the field its pictures are coloured by, its marker, the
axis limits of its pictures, and the colour scale of its animation.

Each case says so in its folder (``cases/<name>/figures.py``, a :class:`Presentation` named
``PRESENTATION``, which :mod:`sphlab.catalogue` hands to the registry); the generic figures, the
animation and the report ask :func:`presentation`. A case without one gets the defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .. import registry


@dataclass(frozen=True)
class Presentation:
    """The figures and picture settings of one case."""

    figures: Callable[[Path], list[Path]] | None = None  # draws the case's figures into plots/
    # the parts ``figures`` is made of, where they need nothing of each other: the end of a run
    # draws them side by side, each in a process of its own (sphlab.io.background.side_by_side)
    figure_parts: tuple[Callable[[Path], list[Path]], ...] = ()
    default_field: str = "p"  # the field of `sphlab plot --time` and `sphlab animate`
    marker: str = "o"  # "s" for particles on a lattice (squares tile the picture)
    animated: bool = False  # a run writes plots/animation.* at the end
    captions: dict[str, str] = field(default_factory=dict)  # figure file name -> caption (report)
    # (params, dx) -> (xlim, ylim): the axes of the case's pictures (default: the particles)
    frame_limits: Callable[[dict, float], tuple] | None = None
    # (params, info, field) -> (lo, hi) or None: an animation's colour scale known before the run
    animation_limits: Callable[[dict, dict, str], tuple[float, float] | None] | None = None
    # the snapshot's fields -> the default field where it depends on them (e.g. p_total)
    field_for_fields: Callable[[dict], str | None] | None = None

    def field_for(self, fields: dict | None) -> str:
        """The default field for these snapshot arrays."""
        if fields is not None and self.field_for_fields is not None:
            chosen = self.field_for_fields(fields)
            if chosen:
                return chosen
        return self.default_field


DEFAULT = Presentation()


def presentation(case: str, definition=None) -> Presentation:
    """The presentation of the case named ``case``: its definition's own ``presentation``
    attribute where it has one (a case defined outside the package, see docs/custom_cases.md;
    ``definition`` or the one registered under that name), else the one registered for that
    name (:mod:`sphlab.registry`), else the defaults."""
    if definition is None:
        definition = registry.definition(case)
    own = getattr(definition, "presentation", None)
    if isinstance(own, Presentation):
        return own
    found = registry.presentation(case)
    return found if isinstance(found, Presentation) else DEFAULT


def case_figures(run_dir: Path) -> list[Path]:
    """Draw the figures of the run's case into ``plots/`` (what ``sphlab plot DIR`` does)."""
    from ..config import CaseError
    from ..io.run_folder import load_run
    run_dir = Path(run_dir)
    params, _ = load_run(run_dir)
    own = presentation(params.get("case", "")).figures
    if own is None:
        raise CaseError(f"{run_dir}/case.toml names no built-in case")
    return list(own(run_dir))
