"""Restart files: ``RUN_DIR/checkpoints/checkpoint_NNNN.h5``.

A checkpoint holds everything a run needs to continue as if it had never stopped: every particle
array (group ``particles``), and the state of the time loop as JSON text (dataset ``state``: the
time, step count, snapshot and checkpoint numbers, the next event times, the probe series, the
scheme's scalar state such as the smallest time step so far), and the scheme's arrays beyond the
particles that its next step needs (group ``scheme``: the latest rates of the predictor-corrector;
the state key ``scheme_arrays`` on writing and reading). Attributes ``format``,
``format_version``, ``sphlab_version``, ``t`` and ``step`` describe the file; ``case_toml`` is the
resolved case it belongs to. Derived structures (cell lists, neighbour lists, work arrays) are not
stored: the scheme rebuilds them when the run resumes.

Files are built in memory and then written atomically (:mod:`sphlab.io.atomic`), so that a full
disk shows as a plain ``OSError`` (ENOSPC) from the one write, never as an HDF5 library error
half-way through a file; after a new one is in place, only the latest :data:`KEEP` are kept.
``NNNN`` counts the checkpoints of a run from 0000.

The JSON keeps float64 bits (Python writes the shortest text that reads back to the same
double), writes inf and NaN as ``Infinity`` and ``NaN``, and tags tuples so that they read back
as tuples.
"""

from __future__ import annotations

import io
import json
import os
import re
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .._version import __version__
from .atomic import atomic_write_bytes
from .snapshots import numbered_files

CHECKPOINT_DIR = "checkpoints"
FORMAT = "sphlab-checkpoint"
FORMAT_VERSION = 1
KEEP = 2
_CHECKPOINT_RE = re.compile(r"^checkpoint_(\d+)\.h5$")


class CheckpointError(ValueError):
    """A checkpoint cannot be read (one-line message)."""


def checkpoint_path(run_dir: str | os.PathLike, index: int) -> Path:
    """Path of checkpoint number ``index`` in ``run_dir``."""
    return Path(run_dir) / CHECKPOINT_DIR / f"checkpoint_{int(index):04d}.h5"


def list_checkpoints(run_dir: str | os.PathLike) -> list[Path]:
    """Checkpoint files of ``run_dir``, oldest first (empty if there are none)."""
    return numbered_files(Path(run_dir) / CHECKPOINT_DIR, _CHECKPOINT_RE)


def _tag(obj: Any) -> Any:
    """``obj`` in JSON-ready form: tuples tagged, numpy scalars and arrays as Python values."""
    if isinstance(obj, tuple):
        return {"__tuple__": [_tag(v) for v in obj]}
    if isinstance(obj, list):
        return [_tag(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): _tag(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return {"__array__": _tag(obj.tolist()), "dtype": obj.dtype.str}
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _untag(obj: Any) -> Any:
    if isinstance(obj, list):
        return [_untag(v) for v in obj]
    if isinstance(obj, dict):
        if set(obj) == {"__tuple__"}:
            return tuple(_untag(v) for v in obj["__tuple__"])
        if set(obj) == {"__array__", "dtype"}:
            return np.array(_untag(obj["__array__"]), dtype=np.dtype(obj["dtype"]))
        return {k: _untag(v) for k, v in obj.items()}
    return obj


def encode_state(state: dict[str, Any]) -> str:
    """The loop state as JSON text (exact floats, inf/NaN allowed, tuples kept)."""
    return json.dumps(_tag(state), allow_nan=True, sort_keys=True)


def decode_state(text: str) -> dict[str, Any]:
    return _untag(json.loads(text))


def write_checkpoint(run_dir: str | os.PathLike, index: int, arrays: dict[str, np.ndarray],
                     state: dict[str, Any], *, case_toml: str = "", keep: int = KEEP) -> Path:
    """Write checkpoint ``index`` atomically, then delete all but the latest ``keep``; return its path.

    ``arrays``: the particle arrays by name; ``state``: JSON-serialisable loop state (must hold
    ``t`` and ``steps``).
    """
    path = checkpoint_path(run_dir, index)
    buffer = io.BytesIO()
    with h5py.File(buffer, "w", track_order=True) as f:
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = np.int64(FORMAT_VERSION)
        f.attrs["sphlab_version"] = __version__
        f.attrs["t"] = np.float64(state["t"])
        f.attrs["step"] = np.int64(state["steps"])
        group = f.create_group("particles", track_order=True)
        for name, arr in arrays.items():
            group.create_dataset(name, data=np.ascontiguousarray(arr))
        state = dict(state)
        scheme_arrays = state.pop("scheme_arrays", None) or {}
        if scheme_arrays:
            group = f.create_group("scheme", track_order=True)
            for name, arr in scheme_arrays.items():
                group.create_dataset(name, data=np.ascontiguousarray(arr))
        f.create_dataset("state", data=np.frombuffer(encode_state(state).encode("utf-8"), dtype=np.uint8))
        f.create_dataset("case_toml", data=np.frombuffer(case_toml.encode("utf-8"), dtype=np.uint8))
    atomic_write_bytes(path, buffer.getbuffer())
    prune_checkpoints(run_dir, keep)
    return path


def prune_checkpoints(run_dir: str | os.PathLike, keep: int = KEEP) -> None:
    """Delete all checkpoints but the latest ``keep`` (``keep`` >= 1)."""
    for old in list_checkpoints(run_dir)[: -max(int(keep), 1)]:
        try:
            old.unlink()
        except FileNotFoundError:
            pass


def read_checkpoint(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any], str]:
    """``(particle arrays, loop state, case_toml)`` of a checkpoint; CheckpointError if unusable."""
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT:
                raise CheckpointError(f"{path} is not a sphlab checkpoint")
            version = int(f.attrs.get("format_version", -1))
            if version != FORMAT_VERSION:
                raise CheckpointError(f"{path} has checkpoint format {version}; this sphlab reads {FORMAT_VERSION}")
            arrays = {name: f["particles"][name][()] for name in f["particles"].keys()}
            state = decode_state(f["state"][()].tobytes().decode("utf-8"))
            if "scheme" in f:
                state["scheme_arrays"] = {name: f["scheme"][name][()] for name in f["scheme"].keys()}
            case_toml = f["case_toml"][()].tobytes().decode("utf-8") if "case_toml" in f else ""
    except CheckpointError:
        raise
    except (OSError, KeyError, ValueError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path} cannot be read: {exc.__class__.__name__}: {exc}") from None
    return arrays, state, case_toml


def latest_checkpoint(run_dir: str | os.PathLike):
    """``(path, arrays, state, case_toml)`` of the newest readable checkpoint, or None if none.

    An unreadable newest file (which atomic writes should make impossible) falls back to the
    one before it."""
    errors = []
    for path in reversed(list_checkpoints(run_dir)):
        try:
            return (path, *read_checkpoint(path))
        except CheckpointError as exc:
            errors.append(str(exc))
    if errors:
        raise CheckpointError(errors[0])
    return None


def write_state_snapshot(path: str | os.PathLike, t: float, step: int, arrays: dict[str, np.ndarray],
                         note: str = "") -> Path:
    """Write particle ``arrays`` at time ``t`` to ``path`` atomically, in the layout of a snapshot
    (:mod:`sphlab.io.snapshots`: attributes ``t``, ``step``, ``sphlab_version``, one dataset per
    field), so that ``read_snapshot`` and ``read_particles`` read it; ``note`` says what it is."""
    path = Path(path)
    buffer = io.BytesIO()
    with h5py.File(buffer, "w", track_order=True) as f:
        f.attrs["t"] = np.float64(t)
        f.attrs["step"] = np.int64(step)
        f.attrs["sphlab_version"] = __version__
        if note:
            f.attrs["note"] = note
        for name, arr in arrays.items():
            f.create_dataset(name, data=np.ascontiguousarray(arr))
    return atomic_write_bytes(path, buffer.getbuffer())
