"""Access to the reference data files shipped in ``sphlab/reference/data``.

Every CSV starts with a ``#`` comment block (source, columns, provenance), then one header line
and the data; ``data/README.md`` lists the files and the conventions.
"""

from __future__ import annotations

from importlib import resources

import numpy as np


def data_path(name: str):
    """Path (a ``Traversable``) of the shipped data file ``name``, e.g. ``"heat_plate_transient.csv"``."""
    path = resources.files("sphlab.reference").joinpath("data", name)
    if not path.is_file():
        raise FileNotFoundError(f"no reference data file {name!r}")
    return path


def read_table(name: str) -> np.ndarray:
    """Read a shipped CSV into a numpy structured array (fields named after the header line).

    The ``#`` lines are skipped before the header is read: numpy's ``comments="#"`` together with
    ``names=True`` would take the first comment line as the header.
    """
    with data_path(name).open("r", encoding="utf-8") as f:
        lines = [line for line in f if not line.startswith("#")]
    return np.genfromtxt(lines, delimiter=",", names=True, dtype=None, encoding=None)


def read_numbers(name: str) -> dict[str, np.ndarray]:
    """Read a shipped CSV of numbers only into float columns by header name: the same values as
    :func:`read_table`, parsed by ``numpy.loadtxt``, faster than ``genfromtxt`` on the long
    measured signals of SPHERIC Test 2."""
    with data_path(name).open("r", encoding="utf-8") as f:
        lines = [line for line in f if not line.startswith("#")]
    names = [n.strip() for n in lines[0].split(",")]
    values = np.loadtxt(lines[1:], delimiter=",", dtype=float, ndmin=2)
    return {n: np.ascontiguousarray(values[:, k]) for k, n in enumerate(names)}
