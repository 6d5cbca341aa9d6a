"""Atomic file writes: write to a temporary file in the same folder, fsync, then rename.

A run killed mid-write leaves either the old file or the new one, never a truncated file.

Temporary names: the file ``DIR/NAME`` (suffix ``SUF``, e.g. ``.json``) is first written as
``DIR/.NAME.<8 hex digits>.tmp<SUF>``, e.g. ``.summary.json.3f9a1c2e.tmp.json``. The name is
hidden (leading ``.``), matches the glob :data:`TEMP_GLOB`, and keeps the original suffix so
libraries that choose a format from the suffix (h5py, matplotlib, meshio) still work.
"""

from __future__ import annotations

import errno
import json
import math
import os
import secrets
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np

TEMP_GLOB = ".*.tmp*"  # matches every temporary file made here (and nothing we keep)


def temporary_name(path: str | os.PathLike, token: str) -> Path:
    """Temporary path used while writing ``path`` (see the module docstring)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{token}.tmp{path.suffix}")


def _reserve_temp(path: Path) -> Path:
    """Create an empty, uniquely named temporary file next to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = temporary_name(path, secrets.token_hex(4))
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # umask applies
        except FileExistsError:
            continue
        os.close(fd)
        return tmp


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(folder: Path) -> None:
    """Make the rename durable (best effort: not every platform can open a folder)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write instead of ``path``; rename it into place on success.

    The yielded file already exists (empty), so open it in a truncating mode (``"w"``,
    ``"wb"``, h5py ``"w"``). The parent folder is created if needed. On an exception the
    temporary file is removed, ``path`` is left untouched and the exception propagates.
    """
    path = Path(path)
    tmp = _reserve_temp(path)
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(path.parent)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return path


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (no newline translation); return the path."""
    return atomic_write_bytes(path, text.encode(encoding))


def json_safe(obj: Any) -> Any:
    """``obj`` with numpy scalars/arrays as Python types and NaN/inf floats as ``None``.

    Dicts, lists and tuples are converted recursively (tuples become lists, dict keys become
    ``str`` unless they are already str/int/float/bool/None); paths become strings.
    """
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        out = {}
        for key, value in obj.items():
            if isinstance(key, np.generic):
                key = key.item()
            if not isinstance(key, (str, int, float, bool)) and key is not None:
                key = str(key)
            out[key] = json_safe(value)
        return out
    if isinstance(obj, (list, tuple)):
        return [json_safe(item) for item in obj]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, complex):
        raise TypeError(f"cannot write complex number {obj!r} as JSON")
    return obj  # let json raise its own error for unsupported types


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as JSON (indent=2, NaN/inf as null, trailing newline) atomically."""
    text = json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n"
    return atomic_write_text(path, text)


def ensure_space(folder: Path, nbytes: int) -> None:
    """Raise OSError(ENOSPC) if ``nbytes`` cannot be written in ``folder``: a full disk must
    stop the run before the HDF5 library starts a file it cannot finish (it reports that
    badly, and may crash on exit)."""
    need = int(nbytes)
    if hasattr(os, "posix_fallocate"):
        tmp = folder / f".space-check.{secrets.token_hex(4)}.tmp"  # matches TEMP_GLOB
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.posix_fallocate(fd, 0, need)
            return
        except OSError as exc:
            if exc.errno in (errno.ENOSPC, errno.EDQUOT):
                raise
        finally:
            os.close(fd)
            os.unlink(tmp)
    if shutil.disk_usage(folder).free < need:  # no fallocate here (or not on this file system)
        raise OSError(errno.ENOSPC, "No space left on device")
