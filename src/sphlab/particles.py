"""Particles: the state of a run as a structure of arrays (SI units).

Positions and velocities are ``(N, dim)`` arrays, ``dim`` 2 or 3.
``kind`` says what a particle is:

* ``FLUID`` (0): moves, carries the conservation laws;
* ``VIRTUAL`` (1): fixed particles that take part in the SPH sums (the paper's virtual particles,
  ghost particles, dummy wall particles);
* ``WALL`` (2): fixed boundary particles that act only through a repulsive force (Lennard-Jones).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

FLUID, VIRTUAL, WALL = 0, 1, 2
KIND_NAMES = ("fluid", "virtual", "wall")

SCALAR_FIELDS = ("rho", "p", "m", "T", "e")
VECTOR_FIELDS = ("x", "v")


@dataclass
class Particles:
    """Particle state. Every array has one row per particle."""

    x: np.ndarray  # position (m), (N, dim)
    v: np.ndarray  # velocity (m/s), (N, dim)
    rho: np.ndarray  # density (kg/m^3)
    p: np.ndarray  # pressure (Pa)
    m: np.ndarray  # mass (kg per m of depth in 2D)
    T: np.ndarray  # temperature (deg C)
    e: np.ndarray  # specific internal energy (J/kg)
    kind: np.ndarray  # FLUID, VIRTUAL or WALL (int8)
    id: np.ndarray = field(default=None)  # stable particle number (int64)
    free_surface: np.ndarray = field(default=None)  # 1 where detected at the free surface

    def __post_init__(self):
        n = len(self.x)
        if self.id is None:
            self.id = np.arange(n, dtype=np.int64)
        if self.free_surface is None:
            self.free_surface = np.zeros(n, dtype=np.int8)
        for f in fields(self):
            arr = getattr(self, f.name)
            if len(arr) != n:
                raise ValueError(f"particle field {f.name!r} has {len(arr)} rows, expected {n}")

    @classmethod
    def create(cls, x, kind, *, v=None, rho=1.0, p=0.0, m=0.0, T=0.0, e=0.0) -> "Particles":
        """Make particles at positions ``x`` (N, dim); scalars broadcast to every particle."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        n = len(x)

        def column(value):
            return np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=np.float64), (n,))).copy()

        return cls(
            x=x.copy(),
            v=np.zeros_like(x) if v is None else np.ascontiguousarray(v, dtype=np.float64).copy(),
            rho=column(rho), p=column(p), m=column(m), T=column(T), e=column(e),
            kind=np.ascontiguousarray(np.broadcast_to(np.asarray(kind, dtype=np.int8), (n,))).copy(),
        )

    @property
    def n(self) -> int:
        return len(self.x)

    @property
    def dim(self) -> int:
        return self.x.shape[1]

    def counts(self) -> dict[str, int]:
        """Number of particles of each kind, by name."""
        return {name: int(np.count_nonzero(self.kind == k)) for k, name in enumerate(KIND_NAMES)}

    def concat(self, other: "Particles") -> "Particles":
        """These particles followed by ``other`` (ids renumbered)."""
        out = {f.name: np.concatenate([getattr(self, f.name), getattr(other, f.name)])
               for f in fields(self) if f.name != "id"}
        return Particles(**out)

    def copy(self) -> "Particles":
        return Particles(**{f.name: getattr(self, f.name).copy() for f in fields(self)})

    def arrays(self) -> dict[str, np.ndarray]:
        """All fields by name (views, not copies)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
