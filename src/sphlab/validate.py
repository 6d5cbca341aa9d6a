"""Validation: each built-in case at its reference settings, against its reference.

The acceptance table :data:`ACCEPTANCE` (from each case's folder, ``cases/<name>/acceptance.py``)
says, per case, which metric of ``summary.json`` is compared with what, and the tolerance it must
stay below:

========  ==============================  ==================================================
case      metric                          passes when
========  ==============================  ==================================================
plate     max_abs_error_interior          < 0.5 °C (steady Fourier series, converged)
tank      pressure_l2_rel_error           < 0.02 (exact hydrostatic pressure)
tank      bottom_pressure_rel_error       < 0.015
tank      max_displacement                < 0.5 dx (standard form); < 1e-9 m (modified form)
tank      max_speed                       < 1e-2 sqrt(g H)
dambreak  front_rmse_vs_martin_moyce_T2.5  < 0.15 (RMS of Z = x/a against Martin & Moyce, T <= 2.5)
========  ==============================  ==================================================

:func:`check_summary` applies the table to one run (the run report shows it too);
:func:`validate` runs the cases (``sphlab validate [CASE...]``) and prints one table.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any, Callable

from .cases import CASES
from .post.acceptance import Check, check_run, check_summary, format_table

CASE_NAMES = tuple(name for name, case in CASES.items() if case.acceptance)  # the registry's order

# the settings each case is validated at (on top of its defaults), and what --quick changes: from
# each case's folder (cases/<name>/acceptance.py)
REFERENCE_SETTINGS: dict[str, dict[str, Any]] = {name: dict(CASES[name].reference_settings) for name in CASE_NAMES}
QUICK_SETTINGS: dict[str, dict[str, Any]] = {name: dict(CASES[name].quick_settings) for name in CASE_NAMES
                                             if CASES[name].quick_settings}
QUICK_NOTE = ("quick validation: the tank runs to t = 1 s instead of 5 s (its pressure errors are "
              "averaged over the last 0.5 s of the run), the 3D dam break to t = 0.6 s (the impact on P1, "
              "H3 and H2 wetting, with that form's limits); plate and dam break are unchanged")

ACCEPTANCE = {name: list(definition.acceptance) for name, definition in CASES.items()}
"""The acceptance table of the built-in cases: per case, the metrics of ``summary.json`` and their
limits."""

__all__ = ["ACCEPTANCE", "CASE_NAMES", "Check", "QUICK_NOTE", "REFERENCE_SETTINGS", "check_run", "check_summary",
           "format_table", "validate"]


def case_settings(case: str, quick: bool = False) -> dict[str, Any]:
    """The overrides a case is validated at (reference settings, then the --quick changes)."""
    settings = dict(REFERENCE_SETTINGS.get(case, {}))
    if quick:
        settings.update(QUICK_SETTINGS.get(case, {}))
    settings["output.vtk"] = False  # not needed to validate
    return settings


def validate(cases=None, *, quick: bool = False, out: str | Path | None = None,
             overrides: dict[str, dict[str, Any]] | None = None, progress: bool = False,
             echo: Callable[[str], None] | None = None) -> tuple[list[Check], bool]:
    """Run ``cases`` (default all) at their reference settings into ``out/<case>`` and check them.

    ``overrides`` maps a case name to extra keys (for tests). ``echo`` receives progress lines.
    Returns (checks, all passed). A run that diverges counts as failed; the others still run.
    """
    from .cases import load_case
    from .config import CaseError
    from .runner import run
    from .simulation import Diverged

    cases = list(cases or CASE_NAMES)
    for name in cases:
        if name not in ACCEPTANCE:
            raise CaseError(f"no validation for case {name!r}; expected one of {', '.join(CASE_NAMES)}")
    echo = echo or (lambda msg: print(msg, file=sys.stderr))
    base = Path(out) if out is not None else Path("runs") / f"validate-{time.strftime('%Y%m%d-%H%M%S')}"
    checks: list[Check] = []
    for name in cases:
        settings = case_settings(name, quick)
        settings.update((overrides or {}).get(name, {}))
        case = load_case(name, overrides=settings)
        shown = ", ".join(f"{k} = {v}" for k, v in settings.items() if k != "output.vtk") or "defaults"
        echo(f"validate {name}: {shown} -> {base / name}")
        tick = time.perf_counter()
        try:
            result = run(case, base / name, progress=progress)
            summary = result.summary
        except Diverged as exc:
            echo(f"  {exc}")
            summary = {"case": name, "status": "diverged", "metrics": {}, "info": case.info}
        echo(f"  done in {time.perf_counter() - tick:.1f} s")
        checks.extend(check_summary({"case": name, **case.params}, summary))
    return checks, all(c.passed for c in checks)
