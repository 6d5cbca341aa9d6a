"""The built-in cases: one folder each, and the registry.

Each case's folder holds everything about it: ``case.py`` (its parameters, set-up, probes and
metrics), ``figures.py`` (its figures, drawn from a run folder) and ``acceptance.py`` (the
settings it is validated at and the limits its metrics must stay below). Adding a case means a
new folder, one line in :data:`CASES` (which hands the definitions to :mod:`sphlab.registry`)
and one in :mod:`sphlab.catalogue` (its figures).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .. import registry
from ..config import CaseError, read_toml
from .base import Case, CaseDefinition
from .dambreak import CASE as DAMBREAK
from .dambreak3d import CASE as DAMBREAK3D
from .plate import CASE as PLATE
from .tank import CASE as TANK

CASES: dict[str, CaseDefinition] = {c.name: c for c in (PLATE, TANK, DAMBREAK, DAMBREAK3D)}  # the paper's order (4.1-4.3), then 3D
for _definition in CASES.values():
    registry.register(_definition)


def builtin_cases() -> dict[str, CaseDefinition]:
    """The built-in cases by name (:data:`CASES`)."""
    return CASES


def resolve_case(name_or_path: str | Path, overrides: dict[str, Any] | None = None) -> tuple[CaseDefinition, dict]:
    """The case definition and its checked parameters (defaults, preset, the file's values, then
    ``overrides``), from a built-in name or a TOML file, without building the case (one-line
    CaseError for a bad key or value)."""
    cases = builtin_cases()
    values: dict[str, Any] = {}
    text = str(name_or_path)
    if text in cases:
        definition = cases[text]
    elif text.endswith(".toml") or Path(text).is_file():
        values = read_toml(Path(text))
        name = values.pop("case", None)
        if name is None:
            raise CaseError(f'case file {text} has no top-level key "case"; expected one of {", ".join(cases)}')
        if not isinstance(name, str) or name not in cases:
            shown = f'"{name}"' if isinstance(name, str) else repr(name)
            raise CaseError(f'case = {shown} in {text} is not a built-in case; expected one of {", ".join(cases)}')
        definition = cases[name]
    else:
        raise CaseError(f"unknown case {text!r}; expected one of {', '.join(cases)} or a .toml file")
    values.update(overrides or {})
    values.pop("case", None)
    return definition, definition.resolve(values)


def load_case(name_or_path: str | Path, overrides: dict[str, Any] | None = None) -> Case:
    """Build a case from a built-in name or a TOML file, with dotted-key ``overrides``.

    >>> case = load_case("plate", overrides={"geometry.np": 30})
    """
    definition, params = resolve_case(name_or_path, overrides)
    try:
        # extreme values may overflow while the particles are laid out; the run checks the
        # initial state (finite, inside the domain) before any work, so no warning is needed here
        with np.errstate(all="ignore"):
            return definition.build(params)
    except CaseError:
        raise
    except (MemoryError, OverflowError, ValueError) as exc:  # e.g. 1e300 particles asked for
        raise CaseError(f"the {definition.name} case cannot be built from these values "
                        f"({exc.__class__.__name__}: {exc}); check the geometry values") from None
