"""HDF5 snapshots: one file per output time, ``RUN_DIR/snapshots/snapshot_NNNN.h5``.

Each file holds the attributes ``t`` (s), ``step`` (int) and ``sphlab_version``, and one
dataset per particle field (``x``, ``v``, ``rho``, ``p``, ``m``, ``T``, ``e``, ``kind``, ``id``,
``free_surface``) followed by any extra per-particle arrays (e.g. ``speed``), in the order
written. ``NNNN`` is the output number, from 0000.
"""

from __future__ import annotations

import os
import re
from dataclasses import fields
from pathlib import Path

import h5py
import numpy as np

from .._version import __version__
from ..particles import Particles
from .atomic import atomic_path

SNAPSHOT_DIR = "snapshots"
PARTICLE_FIELDS = tuple(f.name for f in fields(Particles))
_SNAPSHOT_RE = re.compile(r"^snapshot_(\d+)\.h5$")


def snapshot_path(run_dir: str | os.PathLike, index: int) -> Path:
    """Path of snapshot number ``index`` in ``run_dir``."""
    return Path(run_dir) / SNAPSHOT_DIR / f"snapshot_{int(index):04d}.h5"


def snapshot_index(path: str | os.PathLike) -> int:
    """Output number of a snapshot (or exported) file, from its name ``snapshot_NNNN.*``."""
    match = re.match(r"^snapshot_(\d+)\.", Path(path).name)
    if match is None:
        raise ValueError(f"not a snapshot file name: {Path(path).name!r}")
    return int(match.group(1))


def write_snapshot(run_dir: str | os.PathLike, index: int, t: float, step: int,
                   particles: Particles, extra: dict[str, np.ndarray] | None = None) -> Path:
    """Write snapshot ``index`` (time ``t`` in s, step number ``step``) atomically; return its path.

    ``extra`` maps names to per-particle arrays (first axis of length N); names must not
    clash with particle fields.
    """
    if int(index) < 0:
        raise ValueError(f"snapshot index must be >= 0, got {index}")
    n = particles.n
    extra = dict(extra or {})
    for name, arr in extra.items():
        if name in PARTICLE_FIELDS:
            raise ValueError(f"extra field {name!r} clashes with a particle field")
        if not name or "/" in name:
            raise ValueError(f"invalid extra field name {name!r}")
        if np.ndim(arr) == 0 or len(arr) != n:
            raise ValueError(f"extra field {name!r} must have {n} rows")
    path = snapshot_path(run_dir, index)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w", track_order=True) as f:
            f.attrs["t"] = np.float64(t)
            f.attrs["step"] = np.int64(step)
            f.attrs["sphlab_version"] = __version__
            for name, arr in particles.arrays().items():
                f.create_dataset(name, data=np.ascontiguousarray(arr))
            for name, arr in extra.items():
                f.create_dataset(name, data=np.ascontiguousarray(np.asarray(arr)))
    return path


def numbered_files(folder: str | os.PathLike, pattern: re.Pattern) -> list[Path]:
    """Files of ``folder`` whose names match ``pattern`` (one group: the number), sorted by that
    number (empty if the folder does not exist)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found = []
    for p in folder.iterdir():
        match = pattern.match(p.name)
        if match and p.is_file():
            found.append((int(match.group(1)), p))
    return [p for _, p in sorted(found)]


def list_snapshots(run_dir: str | os.PathLike) -> list[Path]:
    """Snapshot files of ``run_dir``, sorted by output number (empty if there are none)."""
    return numbered_files(Path(run_dir) / SNAPSHOT_DIR, _SNAPSHOT_RE)


def read_snapshot(path: str | os.PathLike) -> tuple[float, int, dict[str, np.ndarray]]:
    """``(t, step, arrays)`` of a snapshot; ``arrays`` holds every dataset, in written order."""
    with h5py.File(path, "r") as f:
        t = float(f.attrs["t"])
        step = int(f.attrs["step"])
        data = {name: f[name][()] for name in f.keys()}
    return t, step, data


def read_particles(path: str | os.PathLike) -> tuple[float, Particles]:
    """``(t, particles)`` rebuilt from a snapshot; fields it lacks get ``Particles.create`` defaults."""
    t, _, data = read_snapshot(path)
    if "x" not in data or "kind" not in data:
        raise ValueError(f"{path}: a snapshot needs at least 'x' and 'kind'")
    base = Particles.create(data["x"], data["kind"]).arrays()
    arrays = {name: np.asarray(data[name], dtype=default.dtype) if name in data else default
              for name, default in base.items()}
    return t, Particles(**arrays)


def snapshot_bytes(particles: Particles) -> int:
    """A generous estimate of a snapshot's size (particle fields and a few extra fields)."""
    return int(1.1 * (sum(a.nbytes for a in particles.arrays().values()) + 4 * 8 * particles.n)) + 65536
