"""Validation: each built-in case at its reference settings, against its reference.

The acceptance table :data:`ACCEPTANCE` says, per case, which metric of ``summary.json`` is
compared with what, and the tolerance it must stay below:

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

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

CASE_NAMES = ("plate", "tank", "dambreak")

# the settings each case is validated at (on top of the case's defaults)
REFERENCE_SETTINGS: dict[str, dict[str, Any]] = {
    "plate": {"geometry.np": 50, "boundary.virtual": "layered"},
    "tank": {"geometry.np": 50, "physics.pressure_form": "standard"},
    "dambreak": {},
}

# --quick: what changes, and the sentence that says so
QUICK_SETTINGS: dict[str, dict[str, Any]] = {"tank": {"time.t_end": 1.0}}
QUICK_NOTE = ("quick validation: the tank runs to t = 1 s instead of 5 s (its pressure errors are "
              "averaged over the last 0.5 s of the run); plate and dam break are unchanged")


@dataclass(frozen=True)
class Criterion:
    """One row of the acceptance table: ``metric`` must stay below ``limit``."""

    metric: str
    limit: Callable[[dict, dict], float]  # (params, summary) -> tolerance in the metric's unit
    limit_text: str  # the tolerance as a formula, e.g. "0.5 dx"
    reference: str  # what the metric compares with
    unit: str = ""
    applies: Callable[[dict], bool] = lambda params: True


def _const(value: float) -> Callable[[dict, dict], float]:
    return lambda params, summary: value


def _dx(params: dict, summary: dict) -> float:
    dx = summary.get("info", {}).get("dx")
    return float(dx) if dx else params["geometry.depth"] / params["geometry.np"]


def _standard(params: dict) -> bool:
    return params.get("physics.pressure_form", "standard") == "standard"


ACCEPTANCE: dict[str, list[Criterion]] = {
    "plate": [
        Criterion("max_abs_error_interior", _const(0.5), "0.5 °C",
                  "Fourier series; beyond one support radius from the sides", "°C"),
    ],
    "tank": [
        Criterion("pressure_l2_rel_error", _const(0.02), "0.02",
                  "exact hydrostatic pressure; RMS error / (ρ0 g H)"),
        Criterion("bottom_pressure_rel_error", _const(0.015), "0.015",
                  "exact hydrostatic pressure on the bottom row"),
        Criterion("max_displacement", lambda p, s: 0.5 * _dx(p, s), "0.5 dx",
                  "0: the water stays at rest", "m", applies=_standard),
        Criterion("max_displacement", _const(1e-9), "1e-9 m",
                  "0: the water stays at rest", "m", applies=lambda p: not _standard(p)),
        Criterion("max_speed", lambda p, s: 1e-2 * math.sqrt(p["physics.gravity"] * p["geometry.depth"]),
                  "1e-2 √(g H)", "0: the water stays at rest", "m/s"),
    ],
    "dambreak": [
        Criterion("front_rmse_vs_martin_moyce_T2.5", _const(0.15), "0.15",
                  "Martin & Moyce (1952) surge front Z(T), T ≤ 2.5"),
    ],
}


@dataclass
class Check:
    """One compared metric of one run."""

    case: str
    metric: str
    value: float | None
    reference: str
    limit: float
    limit_text: str
    unit: str
    passed: bool
    note: str = ""

    def value_text(self, unit: bool = True) -> str:
        if self.value is None or (isinstance(self.value, float) and not math.isfinite(self.value)):
            return self.note or "missing"
        return f"{self.value:.4g}" + (f" {self.unit}" if unit and self.unit else "")

    def tolerance_text(self) -> str:
        own = f"{self.limit:.3g}{(' ' + self.unit) if self.unit else ''}"
        return f"< {self.limit_text}" + (f" = {own}" if self.limit_text.strip() != own.strip() else "")


def check_summary(params: dict, summary: dict) -> list[Check]:
    """The acceptance table applied to one run (its resolved case and its summary)."""
    case = params.get("case") or summary.get("case", "")
    metrics = summary.get("metrics") or {}
    status = str(summary.get("status", "ok"))
    out = []
    for c in ACCEPTANCE.get(case, []):
        if not c.applies(params):
            continue
        limit = float(c.limit(params, summary))
        value = metrics.get(c.metric)
        note = "" if status == "ok" else status.split(":")[0]
        ok = isinstance(value, (int, float)) and math.isfinite(value) and value < limit
        out.append(Check(case, c.metric, None if value is None else float(value), c.reference, limit,
                         c.limit_text, c.unit, bool(ok), note))
    return out


def check_run(run_dir: str | Path) -> list[Check]:
    """The acceptance table applied to a finished run folder."""
    from .io.run_folder import load_run
    params, summary = load_run(Path(run_dir))
    return check_summary(params, summary)


def format_table(checks: list[Check]) -> str:
    """One plain-text table: case, metric, sphlab value, reference, tolerance, pass/fail."""
    head = ("case", "metric", "sphlab", "reference", "tolerance", "result")
    rows = [(c.case, c.metric, c.value_text(), c.reference, c.tolerance_text(), "pass" if c.passed else "FAIL")
            for c in checks]
    widths = [max(len(str(r[k])) for r in [head, *rows]) for k in range(len(head))]

    def line(r):
        return "  ".join(str(v).ljust(w) for v, w in zip(r, widths)).rstrip()

    return "\n".join([line(head), line(tuple("-" * w for w in widths)), *(line(r) for r in rows)])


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
    from .case import load_case
    from .config import CaseError
    from .simulation import Diverged, Simulation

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
            result = Simulation(case, base / name, progress=progress).run()
            summary = result.summary
        except Diverged as exc:
            echo(f"  {exc}")
            summary = {"case": name, "status": "diverged", "metrics": {}, "info": case.info}
        echo(f"  done in {time.perf_counter() - tick:.1f} s")
        checks.extend(check_summary({"case": name, **case.params}, summary))
    return checks, all(c.passed for c in checks)
