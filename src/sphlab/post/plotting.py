"""Figures from a run folder: what every case's figures are made of (reads what the run wrote;
never reaches into the solver).

* :func:`field_figure`: particles coloured by any snapshot field at one output time
  (``sphlab plot DIR --field NAME --time T``);
* the pieces the cases' own figures (``cases/<name>/figures.py``) and the animation are drawn with:
  particles coloured by a field with walls in grey (:func:`scatter_particles`), colour limits
  that ignore a few extreme particles, axis limits that show the whole case, PNG writing.

In every particle picture the fluid (or, for the plate, the real particles) is coloured and the
particles of any other kind (virtual, wall) are drawn in grey; the simulated time is in the title.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..config import CaseError  # noqa: E402
from ..io.atomic import atomic_path  # noqa: E402
from ..io.run_folder import load_run, snapshot_times  # noqa: E402
from ..io.snapshots import read_snapshot  # noqa: E402
from ..particles import FLUID, seen_from  # noqa: E402
from .presentation import presentation  # noqa: E402

DPI = 120
WALL_COLOUR = "0.62"

# name -> (what it is, unit) for colour-bar labels; any other snapshot field is shown without a unit
FIELD_LABELS = {
    "p": ("pressure", "Pa"),
    "p_total": ("pressure p = P + ρ0 g (H - y)", "Pa"),
    "rho": ("density", "kg/m³"),
    "T": ("temperature", "°C"),
    "speed": ("speed |v|", "m/s"),
    "vx": ("velocity x", "m/s"),
    "vy": ("velocity y", "m/s"),
    "m": ("mass", "kg/m"),
    "e": ("specific internal energy", "J/kg"),
    "div_r": ("position divergence ∇·r", "1"),
    "free_surface": ("free-surface flag", "1"),
    "id": ("particle number", ""),
}


def save_png(fig, path: Path, dpi: int = DPI) -> Path:
    """Write the figure as PNG. Every figure here is laid out already (constrained layout, or
    fixed margins), so no ``bbox_inches="tight"`` (which draws the figure a second time); zlib
    level 1 (a slightly larger file, faster to write than at the default level)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", pil_kwargs={"compress_level": 1})
    plt.close(fig)
    return path


def save_pixels(pixels: np.ndarray, path: Path) -> Path:
    """Write an RGB array (rows from the top) as PNG, zlib level 1 as :func:`save_png`."""
    from PIL import Image
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Image.fromarray(np.ascontiguousarray(pixels)).save(tmp, format="PNG", compress_level=1)
    return path


def nearest_snapshot(run_dir: Path, time: float | None):
    snaps, times = snapshot_times(run_dir)
    if not snaps:
        raise CaseError(f"{run_dir} has no snapshots")
    k = len(snaps) - 1 if time is None else int(np.argmin(np.abs(times - time)))
    return snaps[k]


def field_values(fields: dict[str, np.ndarray], name: str) -> np.ndarray:
    """One value per particle of the field ``name``: a snapshot dataset, or ``speed``, ``vx``,
    ``vy`` (from ``v``). Raises CaseError naming the fields there are."""
    if name in ("speed", "v") and "v" in fields and "speed" not in fields:
        return np.linalg.norm(fields["v"], axis=1)
    if name == "v" and "speed" in fields:
        return fields["speed"]
    axes = {"vx": 0, "vy": 1, "vz": 2}
    if name in axes and "v" in fields and fields["v"].shape[1] > axes[name]:
        return fields["v"][:, axes[name]]
    value = fields.get(name)
    if value is None or value.ndim != 1 or value.dtype.kind not in "biuf":
        raise CaseError(f"no field {name!r} in the snapshots; fields: {', '.join(available_fields(fields))}")
    return value.astype(float)


def available_fields(fields: dict[str, np.ndarray]) -> list[str]:
    """The names :func:`field_values` accepts for these snapshot arrays."""
    out = [k for k, v in fields.items() if v.ndim == 1 and v.dtype.kind in "biuf" and k not in ("kind",)]
    if "v" in fields:
        out += [n for n in ("speed", "vx", "vy") if n not in out]
    return out


def field_label(name: str) -> str:
    what, unit = FIELD_LABELS.get(name, (name, ""))
    return f"{what} ({unit})" if unit else what


def default_field(case: str, fields: dict[str, np.ndarray] | None = None) -> str:
    """The field of ``sphlab plot --time`` and ``sphlab animate`` when ``--field`` is not given
    (the case's own choice, see :mod:`sphlab.post.presentation`)."""
    return presentation(case).field_for(fields)


def spacing(summary: dict, x: np.ndarray) -> float:
    dx = summary.get("info", {}).get("dx")
    if dx:
        return float(dx)
    span = np.ptp(x, axis=0)
    return float(math.sqrt(max(span[0] * span[1], 1e-30) / max(len(x), 1)))


def colour_limits(values: np.ndarray, lo: float = 0.5, hi: float = 99.5) -> tuple[float, float]:
    """Colour limits that ignore a few extreme particles (pressure spikes at an impact)."""
    if values.size == 0:
        return 0.0, 1.0
    a, b = np.percentile(values, [lo, hi]) if values.size > 50 else (values.min(), values.max())
    if not b > a:
        a, b = float(values.min()), float(values.max())
        if not b > a:
            a, b = a - 0.5 * (abs(a) or 1.0), b + 0.5 * (abs(b) or 1.0)
    return float(a), float(b)


def marker_area(ax, dx: float) -> float:
    """Marker area (points²) of a disc about one particle spacing across, in the current axes."""
    fig = ax.figure
    ax.apply_aspect()
    box = ax.get_position()
    width_pt = box.width * fig.get_figwidth() * 72.0
    x0, x1 = ax.get_xlim()
    per_m = width_pt / max(abs(x1 - x0), 1e-30)
    return float(np.clip((0.95 * dx * per_m) ** 2, 0.2, 400.0))


def colour_bar_extend(values: np.ndarray, vmin, vmax) -> str:
    """The colour bar's arrows: "min", "max" or "both" where ``values`` go below ``vmin`` or above
    ``vmax``, else "neither"."""
    if vmin is None or vmax is None or not values.size:
        return "neither"
    return {(False, False): "neither", (True, False): "min", (False, True): "max",
            (True, True): "both"}[(bool(values.min() < vmin), bool(values.max() > vmax))]


def scatter_particles(ax, fields, field: str, label: str, cmap="viridis", vmin=None, vmax=None, s=None, dx=None,
             colorbar=True, marker="o", cax=None):
    """Particles coloured by a field; walls (kind != fluid) in grey. ``s`` (points²) or ``dx``
    (m, the particle spacing: markers one spacing across) set the marker size. ``cax``: the axes
    of the colour bar (else it takes room from ``ax``)."""
    fluid = fields["kind"] == FLUID
    x = fields["x"]
    values = field_values(fields, field)[fluid]
    walls = ax.scatter(x[~fluid, 0], x[~fluid, 1], s=2 if s is None else s, c=WALL_COLOUR, marker="s",
                       linewidths=0)
    sc = ax.scatter(x[fluid, 0], x[fluid, 1], s=3 if s is None else s, c=values, cmap=cmap,
                    vmin=vmin, vmax=vmax, linewidths=0, marker=marker)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if colorbar:
        extend = colour_bar_extend(values, vmin, vmax)
        if cax is not None:
            ax.figure.colorbar(sc, cax=cax, label=label, extend=extend)
        else:
            ax.figure.colorbar(sc, ax=ax, label=label, shrink=0.8, extend=extend)
    if s is None and dx is not None:
        area = marker_area(ax, dx)
        sc.set_sizes([area])
        walls.set_sizes([area])
    return sc


def side_view(fields: dict[str, np.ndarray], dx: float) -> dict[str, np.ndarray]:
    """A 3D snapshot's arrays as a view from the side draws them (x across, z up: the plane of the
    2D cases; :func:`seen_from`); the velocity keeps its three components. A 2D snapshot as it is."""
    x = fields["x"]
    if x.shape[1] == 2:
        return fields
    shown = seen_from(x, fields["kind"] == FLUID, (0, 2), dx)
    rows = len(x)
    view = {k: (v[shown] if isinstance(v, np.ndarray) and v.ndim >= 1 and len(v) == rows else v)
            for k, v in fields.items()}
    view["x"] = x[shown][:, [0, 2]]
    view["axis_names"] = np.array(["x", "z"])  # (the panel's axis labels)
    return view


def frame_limits(params: dict, case: str, x: np.ndarray, dx: float):
    """Axis limits that show the whole case (the case's own, e.g. the dam break's tank and not
    just its water; else the particles with a margin of one spacing)."""
    own = presentation(case).frame_limits
    if own is not None:
        return own(params, dx)
    lo, hi = x.min(axis=0), x.max(axis=0)
    return (lo[0] - dx, hi[0] + dx), (lo[1] - dx, hi[1] + dx)


def field_figure(run_dir: Path, field: str | None = None, time: float | None = None,
                 out: Path | None = None) -> Path:
    """Particles coloured by ``field`` at the snapshot nearest to ``time`` (default: the last one),
    with a colour bar; walls in grey; the simulated time in the title. Writes
    ``plots/field_<field>_t<time>.png`` unless ``out`` is given; returns the path."""
    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    t, _, fields = read_snapshot(nearest_snapshot(run_dir, time))
    name = field or default_field(params.get("case", ""), fields)
    values = field_values(fields, name)
    fluid = fields["kind"] == FLUID
    dx = spacing(summary, fields["x"][fluid])
    xlim, ylim = frame_limits(params, params.get("case", ""), fields["x"], dx)
    aspect = (ylim[1] - ylim[0]) / max(xlim[1] - xlim[0], 1e-30)
    width = 9.0
    fig, ax = plt.subplots(figsize=(width, float(np.clip(width * aspect * 0.9 + 1.0, 2.8, 9.0))),
                           layout="constrained")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    vmin, vmax = colour_limits(values[fluid])
    cmap = "inferno" if name == "T" else "plasma" if name == "speed" else "viridis"
    scatter_particles(ax, fields, name, field_label(name), cmap=cmap, vmin=vmin, vmax=vmax, dx=dx,
             marker=presentation(params.get("case", "")).marker)
    ax.set_title(f"{params.get('case', '')}: {field_label(name)}, t = {t:.4g} s")
    path = Path(out) if out is not None else run_dir / "plots" / f"field_{name}_t{t:.4f}.png"
    return save_png(fig, path)

