"""Reading a run folder: its parameters and summary, its probe tables, its snapshot times and
its animation file. No figure code: the report, the validation and the reproduction read run
folders through here without importing matplotlib."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..config import read_toml
from .snapshots import list_snapshots

ANIMATION_NAME = "animation"
"""``plots/animation.mp4`` or ``plots/animation.gif`` of a run folder."""


def load_run(run_dir: Path):
    """(params, summary) of a run folder."""
    run_dir = Path(run_dir)
    params = read_toml(run_dir / "case.toml")
    summary = json.loads((run_dir / "summary.json").read_text()) if (run_dir / "summary.json").exists() else {}
    return params, summary


def read_probe(path: Path) -> dict[str, np.ndarray]:
    """A probe CSV (header row, then numbers) as columns. Also reads numbers written as
    ``np.float64(0.1)`` (the text numpy 2 gives for ``repr`` of a numpy scalar)."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    lines = [ln for ln in lines if ln.strip() and not ln.startswith("#")]
    if not lines:
        return {}
    names = [n.strip() for n in lines[0].split(",")]

    def number(text: str) -> float:
        text = text.strip()
        if text.endswith(")") and "(" in text:
            text = text[text.index("(") + 1:-1]
        try:
            return float(text)
        except ValueError:
            return math.nan

    rows = [[number(c) for c in ln.split(",")] for ln in lines[1:]]
    data = np.array(rows, dtype=float).reshape(len(rows), len(names))
    return {name: data[:, k] for k, name in enumerate(names)}


def snapshot_times(run_dir: Path) -> tuple[list[Path], np.ndarray]:
    """The snapshot files of a run and their times (s), oldest first."""
    import h5py
    snaps = list_snapshots(run_dir)
    times = []
    for s in snaps:
        with h5py.File(s, "r") as f:
            times.append(float(f.attrs["t"]))
    return snaps, np.array(times)


def animation_path(run_dir: Path) -> Path | None:
    """The run's animation file, if it has one."""
    for suffix in (".mp4", ".gif"):
        p = Path(run_dir) / "plots" / f"{ANIMATION_NAME}{suffix}"
        if p.exists():
            return p
    return None
