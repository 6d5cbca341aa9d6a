"""The run's probes: at every probe time the case says what it measures (values by table and
column, :meth:`~sphlab.cases.base.CaseDefinition.probe`); the recorder keeps the series
(checkpoints carry them) and writes each table as ``probes/<table>.csv``: a header row, then one
row per probe time, numbers written so that they read back to the same float64 bits."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import CaseError
from ..io.atomic import atomic_write_text


class ProbeRecorder:
    """Probe tables by name: each a dict of columns (lists of floats), ``t`` first."""

    def __init__(self):
        self.tables: dict[str, dict[str, list[float]]] = {}

    def record(self, values: dict[str, dict[str, float]]) -> None:
        """Append one row to each table in ``values`` (table -> column -> value)."""
        for table, row in values.items():
            columns = self.tables.setdefault(table, {name: [] for name in row})
            for name, value in row.items():
                columns[name].append(float(value))

    def columns(self, table: str) -> dict[str, np.ndarray]:
        """The columns of ``table`` as arrays (empty if nothing was recorded)."""
        return {name: np.asarray(values) for name, values in self.tables.get(table, {}).items()}

    def last_time(self) -> float | None:
        """The latest probe time, or None before the first probe."""
        times = [columns["t"][-1] for columns in self.tables.values() if columns.get("t")]
        return max(times) if times else None

    def write(self, run_dir: Path) -> list[Path]:
        """``probes/<table>.csv`` of every table."""
        out = []
        for table, columns in self.tables.items():
            names = list(columns)
            rows = zip(*(columns[name] for name in names))
            text = ",".join(names) + "\n" + "".join(",".join(repr(float(v)) for v in row) + "\n" for row in rows)
            out.append(atomic_write_text(Path(run_dir) / "probes" / f"{table}.csv", text))
        return out

    def state(self) -> dict[str, list]:
        """The series, for a checkpoint: per table its columns as [name, values] pairs, in order
        (a checkpoint's state may come back with its keys sorted)."""
        return {table: [[name, values] for name, values in columns.items()] for table, columns in self.tables.items()}

    def restore(self, state: dict) -> None:
        """The series of a checkpoint (:meth:`state`)."""
        try:
            self.tables = {table: {str(name): [float(v) for v in values] for name, values in pairs}
                           for table, pairs in state.items()}
        except (TypeError, ValueError):
            raise CaseError("the checkpoint holds its probes in the form of an earlier sphlab version; "
                            "resume it with that version, or run the case again") from None
