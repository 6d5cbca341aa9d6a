"""Where sphlab keeps what it makes once for all runs: the compiled kernels (:mod:`sphlab._jit`)
and the particle panels' backgrounds (:func:`sphlab.post.animation.cached_panel`). No compiled
code here, so that the plotting modules can use it without importing Numba."""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """``SPHLAB_CACHE_DIR`` where it is set, else ``sphlab`` in the user cache folder
    (``XDG_CACHE_HOME``, or ``~/.cache``)."""
    base = os.environ.get("SPHLAB_CACHE_DIR")
    if base:
        return Path(base)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "sphlab"
