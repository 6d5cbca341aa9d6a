"""A run folder: making it (and clearing what a killed or earlier run left in it), and reading
it: its parameters and summary, its probe tables, its snapshot times and its animation file. No
figure code: the report, the validation and the reproduction read run folders through here
without importing matplotlib."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ..config import read_toml
from .atomic import TEMP_GLOB
from .checkpoint import CHECKPOINT_DIR, list_checkpoints
from .snapshots import SNAPSHOT_DIR, list_snapshots

ANIMATION_NAME = "animation"
"""``plots/animation.mp4`` or ``plots/animation.gif`` of a run folder."""
LAST_GOOD_NAME = "last_good.h5"
"""In ``snapshots/``: the state before the step at which a run diverged."""


class OutputError(OSError):
    """The output folder cannot be used (one-line message)."""


def default_run_dir(case_name: str, root: str | Path = "runs", tag: str = "") -> Path:
    """``<root>/<case>-<timestamp><tag>`` (with a number added if that exists)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{case_name}-{stamp}{tag}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = Path(f"{base}-{k}")
    return out


def prepare_run_dir(out: Path) -> Path:
    """Create the run folder and check that it is writable, before any work."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / SNAPSHOT_DIR).mkdir(exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"x")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"output folder {out} is not writable: {exc.strerror or exc}") from None
    return out


def remove_temporaries(run_dir: Path) -> None:
    """Temporary files of a killed session (never complete files)."""
    for folder in (run_dir, run_dir / SNAPSHOT_DIR, run_dir / CHECKPOINT_DIR, run_dir / "probes"):
        if folder.is_dir():
            for tmp in folder.glob(TEMP_GLOB):
                try:
                    tmp.unlink()
                except OSError:
                    pass


def clear_stale(run_dir: Path) -> None:
    """A fresh run into a used folder: its old checkpoints and summary would belong to another run."""
    remove_temporaries(run_dir)
    for path in [*list_checkpoints(run_dir), run_dir / "summary.json", run_dir / SNAPSHOT_DIR / LAST_GOOD_NAME]:
        try:
            path.unlink()
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise OutputError(f"output folder {run_dir} is not writable: {exc.strerror or exc}") from None


SUMMARY_NAME = "summary.json"


def read_summary(run_dir: str | Path) -> dict:
    """A run's ``summary.json`` as a dict; {} where there is none, or it cannot be read (a run
    that never finished, a folder being written)."""
    try:
        data = json.loads((Path(run_dir) / SUMMARY_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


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
