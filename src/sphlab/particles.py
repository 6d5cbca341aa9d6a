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


def seen_from(x: np.ndarray, fluid: np.ndarray, axes: tuple[int, int], dx: float) -> np.ndarray:
    """The particles a view of a 3D run draws with the coordinates ``axes`` across and up, ordered
    from the far side to the near one (the nearest painted last): every fluid particle, and the
    walls whose depth (the coordinate the view looks along) lies within the fluid's, so that the
    near side wall does not hide a view from the side, nor the floor a view from above. In 2D:
    every particle, in order."""
    if x.shape[1] == 2:
        return np.arange(len(x))
    across, up = axes
    # the viewer on the side that across x up points to (from the side, y < 0; from above, z > 0)
    depth = x[:, 3 - across - up] * (1.0 if (up - across) % 3 == 1 else -1.0)  # grows towards the viewer
    if np.any(fluid):
        lo, hi = depth[fluid].min() - 0.5 * dx, depth[fluid].max() + 0.5 * dx
        shown = np.flatnonzero(fluid | ((depth >= lo) & (depth <= hi)))
    else:
        shown = np.arange(len(x))
    return shown[np.argsort(depth[shown], kind="stable")]
