"""The acceptance check of a run: each metric its case limits (``cases/<name>/acceptance.py``)
against its limit, as the run report and ``sphlab validate`` show it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .. import registry
from ..io.run_folder import load_run


def acceptance_table() -> dict[str, list]:
    """The acceptance table of the registered cases: per case, the metrics of ``summary.json`` and
    their limits (:class:`~sphlab.cases.base.Criterion`; what ``sphlab validate`` lists)."""
    return {name: list(definition.acceptance) for name, definition in registry.DEFINITIONS.items()}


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
    definition = registry.definition(case)
    for c in (definition.acceptance if definition is not None else []):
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
