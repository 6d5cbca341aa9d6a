"""The registry of cases: each case's definition by name, and how its runs are shown.

The cases hand themselves in: :mod:`sphlab.cases` registers the built-in definitions (their
set-up, probes, metrics and acceptance limits), and :mod:`sphlab.catalogue` their presentations
(each case folder's ``figures.py``). Post-processing looks a case up here by the name its run
folder gives, and never imports :mod:`sphlab.cases`: the registry sits below both.
"""

from __future__ import annotations

from typing import Any

DEFINITIONS: dict[str, Any] = {}
"""The case definitions by name (:class:`sphlab.cases.base.CaseDefinition`)."""

PRESENTATIONS: dict[str, Any] = {}
"""The presentation of each case by name (:class:`sphlab.post.presentation.Presentation`)."""


def register(definition, presentation=None) -> None:
    """Register ``definition`` under its name, and its ``presentation`` where given."""
    DEFINITIONS[definition.name] = definition
    if presentation is not None:
        PRESENTATIONS[definition.name] = presentation


def definition(name: str):
    """The definition registered as ``name``, or None."""
    return DEFINITIONS.get(name)


def presentation(name: str):
    """The presentation registered for ``name``, or None."""
    return PRESENTATIONS.get(name)
