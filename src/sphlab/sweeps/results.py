"""The results of a sweep: the table ``results.csv`` (one row per run: the varied keys, status,
steps, wall time, worker, message and every metric), read back with numbers as numbers, and its
plots, each numeric metric against each varied key.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
from pathlib import Path
from typing import Any

from .runs import _text

RESULTS_NAME = "results.csv"
FIXED_COLUMNS = ("run", "status", "steps", "wall_s", "worker", "message")


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return value


def results_csv(rows: list[dict[str, Any]], varied: list[str]) -> str:
    """The results table as CSV text: run, the varied keys, status, steps, wall_s, worker,
    message, then every metric (the union over the runs, in the order they first appear)."""
    metrics: list[str] = []
    for row in rows:
        for key in row.get("metrics", {}):
            if key not in metrics:
                metrics.append(key)
    columns = ["run", *varied, *FIXED_COLUMNS[1:], *metrics]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        flat = {**row, **{k: v for k, v in row.get("metrics", {}).items()}}
        writer.writerow([_cell(flat.get(c)) for c in columns])
    return buf.getvalue()


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """``results.csv`` back as rows of values (numbers as numbers, empty cells as None)."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    return [{k: _value(v) for k, v in r.items()} for r in rows]


def _value(text: str) -> Any:
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def numeric_metrics(rows: list[dict[str, Any]]) -> list[str]:
    """The metrics that are numbers in at least one run."""
    names: list[str] = []
    for row in rows:
        for key, value in row.get("metrics", {}).items():
            if isinstance(value, (int, float)) and not isinstance(value, bool) and key not in names:
                names.append(key)
    return names


def plot_results(rows: list[dict[str, Any]], vary: dict[str, list[Any]], out_dir: Path) -> list[Path]:
    """``out_dir/<metric>_vs_<key>.png``: each numeric metric against each varied key, one line per
    combination of the other varied keys."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for metric in numeric_metrics(rows):
        for key, values in vary.items():
            numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
            others = [k for k in vary if k != key]
            fig, ax = plt.subplots(figsize=(6.0, 4.0))
            for combo in itertools.product(*(vary[k] for k in others)):
                fixed = dict(zip(others, combo))
                xs, ys = [], []
                for i, v in enumerate(values):
                    row = next((r for r in rows if r[key] == v and all(r[k] == fixed[k] for k in others)), None)
                    y = row.get("metrics", {}).get(metric) if row is not None and row.get("status") == "ok" else None
                    xs.append(v if numeric else i)
                    ys.append(y if isinstance(y, (int, float)) and not isinstance(y, bool) else math.nan)
                label = ", ".join(f"{k.rsplit('.', 1)[-1]} = {fixed[k]}" for k in others) or None
                ax.plot(xs, ys, "o-", label=label)
            if not numeric:
                ax.set_xticks(range(len(values)), [str(v) for v in values])
            ax.set_xlabel(key)
            ax.set_ylabel(metric)
            ax.set_title(f"{metric} against {key.rsplit('.', 1)[-1]}")
            ax.grid(True, alpha=0.3)
            if others:
                ax.legend(fontsize=8)
            fig.tight_layout()
            path = out_dir / f"{_text(metric)}_vs_{_text(key)}.png"
            fig.savefig(path, dpi=100)
            plt.close(fig)
            written.append(path)
    return written
