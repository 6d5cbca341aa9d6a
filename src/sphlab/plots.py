"""Figures and animations from a finished run folder (reads what the run wrote; never reaches into
the solver).

* :func:`case_figures`: the case's own figures (``plots/*.png``), the default of ``sphlab plot``.
* :func:`field_figure`: particles coloured by any snapshot field at one output time
  (``sphlab plot DIR --field NAME --time T``).
* :func:`animate`: the particles over the whole run, ``plots/animation.mp4`` when imageio-ffmpeg
  is installed (``pip install sphlab[video]``), else ``plots/animation.gif``.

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

from .config import CaseError  # noqa: E402
from .io.atomic import atomic_path  # noqa: E402
from .io.run_folder import ANIMATION_NAME, load_run, read_probe, snapshot_times  # noqa: E402
from .io.snapshots import list_snapshots, read_snapshot  # noqa: E402
from .particles import FLUID  # noqa: E402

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

DEFAULT_FIELD = {"plate": "T", "tank": "p", "dambreak": "speed"}
"""The field of ``sphlab plot --time`` and ``sphlab animate`` when ``--field`` is not given."""

ANIMATION_FRAMES = 30  # frames of the animation a run writes


# -- run folder access -------------------------------------------------------------------------
def _save(fig, path: Path, dpi: int = DPI) -> Path:
    """Write the figure as PNG. Every figure here has a layout engine (constrained layout), so no
    ``bbox_inches="tight"`` (which draws the figure a second time); zlib level 1 (the dam
    break's fields figure: 14 % larger, 0.2 s less of its 1.3 s)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", pil_kwargs={"compress_level": 1})
    plt.close(fig)
    return path


def _nearest_snapshot(run_dir: Path, time: float | None):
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
    name = DEFAULT_FIELD.get(case, "p")
    if case == "tank" and fields is not None and "p_total" in fields:
        return "p_total"  # the modified form stores P; p_total is the physical pressure
    return name


def _spacing(summary: dict, x: np.ndarray) -> float:
    dx = summary.get("info", {}).get("dx")
    if dx:
        return float(dx)
    span = np.ptp(x, axis=0)
    return float(math.sqrt(max(span[0] * span[1], 1e-30) / max(len(x), 1)))


def _limits(values: np.ndarray, lo: float = 0.5, hi: float = 99.5) -> tuple[float, float]:
    """Colour limits that ignore a few extreme particles (pressure spikes at an impact)."""
    if values.size == 0:
        return 0.0, 1.0
    a, b = np.percentile(values, [lo, hi]) if values.size > 50 else (values.min(), values.max())
    if not b > a:
        a, b = float(values.min()), float(values.max())
        if not b > a:
            a, b = a - 0.5 * (abs(a) or 1.0), b + 0.5 * (abs(b) or 1.0)
    return float(a), float(b)


def _marker_area(ax, dx: float) -> float:
    """Marker area (points²) of a disc about one particle spacing across, in the current axes."""
    fig = ax.figure
    ax.apply_aspect()
    box = ax.get_position()
    width_pt = box.width * fig.get_figwidth() * 72.0
    x0, x1 = ax.get_xlim()
    per_m = width_pt / max(abs(x1 - x0), 1e-30)
    return float(np.clip((0.95 * dx * per_m) ** 2, 0.2, 400.0))


def _scatter(ax, fields, field: str, label: str, cmap="viridis", vmin=None, vmax=None, s=None, dx=None,
             colorbar=True, marker="o"):
    """Particles coloured by a field; walls (kind != fluid) in grey. ``s`` (points²) or ``dx``
    (m, the particle spacing: markers one spacing across) set the marker size."""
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
        extend = "neither"
        if vmin is not None and vmax is not None and values.size:
            extend = {(False, False): "neither", (True, False): "min", (False, True): "max",
                      (True, True): "both"}[(bool(values.min() < vmin), bool(values.max() > vmax))]
        ax.figure.colorbar(sc, ax=ax, label=label, shrink=0.8, extend=extend)
    if s is None and dx is not None:
        area = _marker_area(ax, dx)
        sc.set_sizes([area])
        walls.set_sizes([area])
    return sc


def _frame_limits(params: dict, case: str, x: np.ndarray, dx: float):
    """Axis limits that show the whole case (the tank of the dam break, not just the water)."""
    pad = dx
    if case == "dambreak":
        info_h = params.get("geometry.column_height", 0.0)
        top = 1.6 * info_h
        return (-pad - 3 * dx, params["geometry.tank_length"] + pad + 3 * dx), (-pad - 3 * dx, top)
    lo, hi = x.min(axis=0), x.max(axis=0)
    return (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad)


# -- the case's own figures --------------------------------------------------------------------
def case_figures(run_dir: Path) -> list[Path]:
    """Draw the figures of the run's case into ``plots/`` (what ``sphlab plot DIR`` does)."""
    from .case import builtin_cases
    run_dir = Path(run_dir)
    params, _ = load_run(run_dir)
    cases = builtin_cases()
    if params.get("case") not in cases:
        raise CaseError(f"{run_dir}/case.toml names no built-in case")
    return list(cases[params["case"]].plots(run_dir))


def plate_figures(run_dir: Path) -> list[Path]:
    """SPH temperature, the Fourier-series solution and the error map, side by side."""
    from .cases.plate import PlateCase

    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    t, _, fields = read_snapshot(list_snapshots(run_dir)[-1])
    real = fields["kind"] == FLUID
    x, T = fields["x"][real], fields["T"][real]
    n = params["geometry.np"]
    size = params["geometry.size"]
    steady = bool(summary.get("metrics", {}).get("t_steady"))
    T_ref = PlateCase.reference_field(params, x, t, steady)
    order = np.lexsort((x[:, 0], x[:, 1]))
    grid = lambda f: f[order].reshape(n, n)  # noqa: E731
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8), layout="constrained")
    vmin, vmax = min(T.min(), T_ref.min()), max(T.max(), T_ref.max())
    panels = [(grid(T), "SPH temperature", "T (°C)", "inferno", (vmin, vmax)),
              (grid(T_ref), "Fourier series" + (" (steady)" if steady else f" (t = {t:.3g} s)"), "T (°C)",
               "inferno", (vmin, vmax)),
              (grid(T - T_ref), "error, SPH - series", "ΔT = T_SPH - T_series (°C)", "RdBu_r", None)]
    err = np.abs(T - T_ref)
    # the error peaks at the corners, where the side temperatures jump: scale the map by the
    # interior error (beyond one support radius from the sides) so that the bulk shows too
    radius = summary.get("info", {}).get("support_radius", 2.5 * size / n)
    wall_distance = np.minimum.reduce([x[:, 0], size - x[:, 0], x[:, 1], size - x[:, 1]])
    interior = wall_distance > radius
    e_all = float(err.max()) or 1.0
    e_in = float(err[interior].max()) if np.any(interior) else e_all
    e_lim = min(e_all, 3.0 * e_in) if e_in > 0 else e_all
    if e_lim < e_all:
        panels[2] = panels[2][:1] + (f"error, SPH - series (colours clipped at ±{e_lim:.2g} °C)",) + panels[2][2:]
    for ax, (field, title, label, cmap, lim) in zip(axes, panels):
        extend = "neither"
        if lim is None:
            lim = (-e_lim, e_lim)
            extend = "both" if e_lim < e_all else "neither"
        im = ax.imshow(field, origin="lower", extent=(0, size, 0, size), cmap=cmap, vmin=lim[0], vmax=lim[1])
        ax.set_title(title)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        fig.colorbar(im, ax=ax, label=label, shrink=0.9, extend=extend)
    fig.suptitle(f"plate, {n} x {n}, {params['physics.kernel']}, {params['boundary.virtual']} virtual particles, "
                 f"t = {t:.4g} s; max |ΔT| = {e_all:.3g} °C, {e_in:.3g} °C in the interior")
    return [_save(fig, run_dir / "plots" / "temperature.png")]


def tank_figures(run_dir: Path) -> list[Path]:
    """Pressure field beside the exact field, pressure against depth, kinetic energy against time."""
    from .reference.hydrostatic import linear_hydrostatic_pressure, tait_hydrostatic_pressure
    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    t, _, fields = read_snapshot(list_snapshots(run_dir)[-1])
    fluid = fields["kind"] == FLUID
    pressure_key = "p_total" if "p_total" in fields else "p"
    depth = params["geometry.depth"]
    rho0, g = params["physics.rho0"], params["physics.gravity"]
    form = params["physics.pressure_form"]
    dx = _spacing(summary, fields["x"][fluid])
    y = fields["x"][:, 1]
    exact = {"p_exact": linear_hydrostatic_pressure(np.clip(depth - y, 0, None), rho0=rho0, g=g)}
    vmin, vmax = _limits(np.concatenate([fields[pressure_key][fluid], exact["p_exact"][fluid]]), 0, 100)

    fig, axes = plt.subplots(1, 3, figsize=(17, 5.2), layout="constrained")
    _scatter(axes[0], fields, pressure_key, "p (Pa)", vmin=vmin, vmax=vmax, dx=dx, marker="s")
    axes[0].set_title(f"SPH pressure, t = {t:.3g} s ({form} form)")
    _scatter(axes[1], {**fields, **exact}, "p_exact", "p (Pa)", vmin=vmin, vmax=vmax, dx=dx, marker="s")
    axes[1].set_title("exact: ρ0 g (H - y)")
    yf = y[fluid]
    p = fields[pressure_key][fluid]
    yy = np.linspace(0, depth, 200)
    ax = axes[2]
    ax.plot(p, depth - yf, ".", ms=2.5, label="SPH particles")
    ax.plot(linear_hydrostatic_pressure(depth - yy, rho0=rho0, g=g), depth - yy, "k-", lw=1, label="ρ0 g (H - y)")
    info = summary.get("info", {})
    if form == "standard" and info.get("B"):
        ax.plot(tait_hydrostatic_pressure(depth - yy, rho0=rho0, g=g, B=info["B"], gamma=params["physics.gamma"]),
                depth - yy, "r--", lw=1, label="Tait fluid, exact")
    ax.invert_yaxis()
    ax.set_xlabel("p (Pa)")
    ax.set_ylabel("depth H - y (m)")
    ax.legend()
    ax.set_title("pressure against depth")
    out = [_save(fig, run_dir / "plots" / "pressure.png")]

    # kinetic energy: from the probe file when the run wrote one, else from the snapshots
    probe = run_dir / "probes" / "tank.csv"
    data = read_probe(probe) if probe.exists() else {}
    if "kinetic_energy" in data and len(data["t"]):
        t_ke, ke, source = data["t"], data["kinetic_energy"], "probes/tank.csv"
    else:
        t_ke, ke = [], []
        for s in list_snapshots(run_dir):
            ts, _, f = read_snapshot(s)
            fl = f["kind"] == FLUID
            t_ke.append(ts)
            ke.append(0.5 * float(np.sum(f["m"][fl] * np.sum(f["v"][fl] ** 2, axis=1))))
        t_ke, ke, source = np.array(t_ke), np.array(ke), "snapshots"
    fig, ax = plt.subplots(figsize=(7.5, 4.2), layout="constrained")
    if np.any(ke > 0):
        ax.semilogy(t_ke, np.where(ke > 0, ke, np.nan), "C0-")
    else:
        ax.plot(t_ke, ke, "C0-")
        ax.text(0.5, 0.5, "the fluid stays exactly at rest", transform=ax.transAxes, ha="center")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("kinetic energy ½ Σ m v² (J/m)")
    ax.set_title(f"kinetic energy of the fluid ({form} form; from {source})")
    ax.grid(True, which="both", alpha=0.3)
    out.append(_save(fig, run_dir / "plots" / "kinetic_energy.png"))
    return out


def dambreak_figures(run_dir: Path) -> list[Path]:
    """Pressure and speed at t = 0.1, 0.2, 0.3 s; front Z(T) and height H(tau) against Martin & Moyce."""
    from .reference import martin_moyce
    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    info = summary.get("info", {})
    snaps, times = snapshot_times(run_dir)
    out = []
    wanted = [t for t in (0.1, 0.2, 0.3) if len(times) and t <= times[-1] + 1e-9] or [float(times[-1])]
    fig, axes = plt.subplots(len(wanted), 2, figsize=(15, 2.7 * len(wanted) + 0.6), squeeze=False,
                             layout="constrained")
    for row, tw in enumerate(wanted):
        k = int(np.argmin(np.abs(times - tw)))
        t, _, fields = read_snapshot(snaps[k])
        fluid = fields["kind"] == FLUID
        dx = _spacing(summary, fields["x"][fluid])
        xlim, ylim = _frame_limits(params, "dambreak", fields["x"], dx)
        pmax = float(np.percentile(fields["p"][fluid], 99)) or 1.0
        for col, (name, label, cmap, lim) in enumerate(
                [("p", "p (Pa)", "viridis", (0.0, pmax)), ("speed", "|v| (m/s)", "plasma", (None, None))]):
            ax = axes[row, col]
            ax.set_xlim(*xlim)
            ax.set_ylim(*ylim)
            _scatter(ax, fields, name, label, cmap=cmap, vmin=lim[0], vmax=lim[1], dx=dx)
            ax.set_title(f"{'pressure' if name == 'p' else 'speed'}, t = {t:.3g} s")
    out.append(_save(fig, run_dir / "plots" / "fields.png"))

    a = info.get("column_width", params["geometry.column_width"])
    n2 = info.get("n2", params["geometry.column_height"] / params["geometry.column_width"])
    n2_data = 1 if n2 < 1.5 else 2
    g = params["physics.gravity"]
    if not ((run_dir / "probes" / "front.csv").is_file() and (run_dir / "probes" / "height.csv").is_file()):
        return out  # no probes (a run that stopped early): no front and height figure
    front = read_probe(run_dir / "probes" / "front.csv")
    height = read_probe(run_dir / "probes" / "height.csv")
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6), layout="constrained")
    T_data, Z_data = martin_moyce.surge_front(n2_data)
    axes[0].plot(T_data, Z_data, "ko", mfc="none", label=f"Martin & Moyce (1952), n² = {n2_data}")
    axes[0].plot(martin_moyce.front_time(front["t"], width=a, n2=n2, g=g), front["x"] / a, "C0-", label="sphlab")
    rmse = summary.get("metrics", {}).get("front_rmse_vs_martin_moyce_T2.5")
    title = "surge front" + (f" (RMS ΔZ for T ≤ 2.5: {rmse:.3f})" if isinstance(rmse, float) else "")
    axes[0].set_xlabel("T = n t √(g/a)")
    axes[0].set_ylabel("Z = x / a")
    axes[0].set_title(title)
    axes[0].legend()
    tau_data, H_data = martin_moyce.residual_height(n2_data)
    axes[1].plot(tau_data, H_data, "ko", mfc="none", label=f"Martin & Moyce (1952), n² = {n2_data}")
    axes[1].plot(martin_moyce.height_time(height["t"], width=a, g=g), height["h"] / (n2 * a), "C1-",
                 label="sphlab")
    axes[1].set_xlabel("τ = t √(g/a)")
    axes[1].set_ylabel("H = η / (n² a)")
    axes[1].set_title("residual column height at the left wall")
    axes[1].legend()
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"dam break, a = {a:.4g} m, n² = {n2:.3g}, {params['physics.kernel']}, preset {params.get('preset')}")
    out.append(_save(fig, run_dir / "plots" / "front_height.png"))
    return out


# -- any field at any time ---------------------------------------------------------------------
def field_figure(run_dir: Path, field: str | None = None, time: float | None = None,
                 out: Path | None = None) -> Path:
    """Particles coloured by ``field`` at the snapshot nearest to ``time`` (default: the last one),
    with a colour bar; walls in grey; the simulated time in the title. Writes
    ``plots/field_<field>_t<time>.png`` unless ``out`` is given; returns the path."""
    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    t, _, fields = read_snapshot(_nearest_snapshot(run_dir, time))
    name = field or default_field(params.get("case", ""), fields)
    values = field_values(fields, name)
    fluid = fields["kind"] == FLUID
    dx = _spacing(summary, fields["x"][fluid])
    xlim, ylim = _frame_limits(params, params.get("case", ""), fields["x"], dx)
    aspect = (ylim[1] - ylim[0]) / max(xlim[1] - xlim[0], 1e-30)
    width = 9.0
    fig, ax = plt.subplots(figsize=(width, float(np.clip(width * aspect * 0.9 + 1.0, 2.8, 9.0))),
                           layout="constrained")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    vmin, vmax = _limits(values[fluid])
    cmap = "inferno" if name == "T" else "plasma" if name == "speed" else "viridis"
    _scatter(ax, fields, name, field_label(name), cmap=cmap, vmin=vmin, vmax=vmax, dx=dx,
             marker="s" if params.get("case") in ("plate", "tank") else "o")
    ax.set_title(f"{params.get('case', '')}: {field_label(name)}, t = {t:.4g} s")
    path = Path(out) if out is not None else run_dir / "plots" / f"field_{name}_t{t:.4f}.png"
    return _save(fig, path)


# -- animation ---------------------------------------------------------------------------------
def _ffmpeg_exe() -> str | None:
    """The ffmpeg binary of imageio-ffmpeg (``pip install sphlab[video]``), or None."""
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:  # not installed, or no binary for this platform
        return None


def _write_gif(path: Path, frames: list[np.ndarray], fps: int) -> None:
    """Frames (RGB arrays) as a looping GIF, one palette for all (the first frame's, which holds
    the colour bar: every colour of the field is in it)."""
    from PIL import Image
    first = Image.fromarray(frames[0]).quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [first] + [Image.fromarray(f).quantize(palette=first, dither=Image.Dither.NONE) for f in frames[1:]]
    with atomic_path(path) as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def _write_mp4(path: Path, frames: list[np.ndarray], fps: int, exe: str) -> None:
    """Frames (RGB arrays) as an H.264 MP4 through the ffmpeg binary of imageio-ffmpeg."""
    import subprocess
    height, width = frames[0].shape[:2]
    pad_w, pad_h = width + width % 2, height + height % 2  # yuv420p needs even sizes
    with atomic_path(path) as tmp:
        cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}",
               "-r", str(fps), "-i", "-", "-vf", f"pad={pad_w}:{pad_h}", "-c:v", "libx264", "-pix_fmt", "yuv420p",
               "-b:v", "1800k", "-f", "mp4", str(tmp)]
        proc = subprocess.run(cmd, input=b"".join(np.ascontiguousarray(f).tobytes() for f in frames),
                              capture_output=True)
        if proc.returncode != 0:
            raise RuntimeError(f"ffmpeg failed: {proc.stderr.decode(errors='replace').strip()[:200]}")


def frame_pick(n_snapshots: int, max_frames: int) -> np.ndarray:
    """Indices of the snapshots an animation shows: at most ``max_frames``, evenly spaced, the
    first and the last included."""
    return np.unique(np.round(np.linspace(0, n_snapshots - 1, min(max_frames, n_snapshots))).astype(int))


def animation_limits(params: dict, info: dict, field: str) -> tuple[float, float] | None:
    """Colour limits of an animation known before the run, or None: for the dam break's speed,
    0 to sqrt(2 g H), the speed of a free fall from the column height H (the flow stays below it)."""
    if params.get("case") == "dambreak" and field == "speed":
        height = info.get("column_height", params.get("geometry.column_height"))
        if height:
            return 0.0, float(math.sqrt(2.0 * params["physics.gravity"] * height))
    return None


class FrameRecorder:
    """The frames of an animation, drawn one at a time as snapshots come (during a run, on the
    output thread, or from the files afterwards), each at once turned into pixels.

    The axes, walls and colour bar are drawn once, with the first frame; each frame then draws
    only the particles and the title over that background (blitting), straight from the
    arrays. Uses its own figure (no pyplot state), so it can draw on any one thread.
    """

    def __init__(self, params: dict, summary: dict, field: str, limits: tuple[float, float], dpi: int = 72,
                 wanted: set[int] | None = None):
        """``wanted``: the snapshot indices whose frames a run asks for (:meth:`add` is called
        for those only)."""
        self.wanted = wanted if wanted is not None else set()
        self.params = params
        self.summary = summary
        self.case = params.get("case", "")
        self.field = field
        self.limits = limits
        self.dpi = dpi
        self.pixels: dict[int, np.ndarray] = {}  # snapshot index -> RGB frame
        self._fig = None

    def _setup(self, t: float, fields: dict) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        name = self.field
        fluid0 = fields["kind"] == FLUID
        dx = _spacing(self.summary, fields["x"][fluid0])
        xlim, ylim = _frame_limits(self.params, self.case, fields["x"], dx)
        aspect = (ylim[1] - ylim[0]) / max(xlim[1] - xlim[0], 1e-30)
        width = 7.0
        fig = Figure(figsize=(width, float(np.clip(width * aspect * 0.85 + 0.9, 2.4, 7.0))), dpi=self.dpi,
                     layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        cmap = "inferno" if name == "T" else "plasma" if name == "speed" else "viridis"
        self._sc = _scatter(ax, fields, name, field_label(name), cmap=cmap, vmin=self.limits[0],
                            vmax=self.limits[1], dx=dx, marker="s" if self.case in ("plate", "tank") else "o")
        self._title = ax.set_title(self._title_text(t))
        self._sc.set_animated(True)
        self._title.set_animated(True)
        fig.canvas.draw()  # the layout and the background, once
        fig.set_layout_engine("none")
        self._background = fig.canvas.copy_from_bbox(fig.bbox)
        self._ax = ax
        self._fig = fig

    def _title_text(self, t: float) -> str:
        return f"{self.case}: {field_label(self.field)}, t = {t:.3f} s"

    def add(self, index: int, t: float, fields: dict) -> None:
        """Draw the frame of snapshot ``index`` (time ``t``, its arrays ``fields``)."""
        if self._fig is None:
            self._setup(t, fields)
        fl = fields["kind"] == FLUID
        self._sc.set_offsets(fields["x"][fl])
        self._sc.set_array(field_values(fields, self.field)[fl])
        self._title.set_text(self._title_text(t))
        canvas = self._fig.canvas
        canvas.restore_region(self._background)
        self._ax.draw_artist(self._sc)
        self._ax.draw_artist(self._title)
        self.pixels[index] = np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def write(self, run_dir: Path, indices, *, fps: int = 8, fmt: str | None = None) -> Path:
        """Encode the frames of the snapshots ``indices`` (in order) as ``plots/animation.mp4``
        (imageio-ffmpeg installed, and ``fmt`` not "gif") or ``plots/animation.gif``."""
        pixels = [self.pixels[int(k)] for k in indices]
        exe = None if fmt == "gif" else _ffmpeg_exe()
        suffix = ".mp4" if exe else ".gif"
        path = Path(run_dir) / "plots" / f"{ANIMATION_NAME}{suffix}"
        path.parent.mkdir(parents=True, exist_ok=True)
        if exe:
            _write_mp4(path, pixels, fps, exe)
        else:
            _write_gif(path, pixels, fps)
        other = path.with_suffix(".gif" if suffix == ".mp4" else ".mp4")
        if other.exists():  # one animation per run folder: drop one of the other format
            other.unlink()
        return path


def animate(run_dir: Path, field: str | None = None, *, max_frames: int = ANIMATION_FRAMES, fps: int = 8, dpi: int = 72,
            fmt: str | None = None, recorded: FrameRecorder | None = None) -> Path:
    """Animate the particles coloured by ``field`` over the run's snapshots (at most
    ``max_frames`` of them, evenly spaced, first and last included; one colour scale for all:
    the 1st to 99th percentile of the field over the frames).

    Writes ``plots/animation.mp4`` (imageio-ffmpeg installed) or ``plots/animation.gif``;
    ``fmt="gif"`` forces the GIF. Every frame shows the simulated time. Returns the path.

    ``recorded``: frames a run drew while it ran (:class:`FrameRecorder`); used when it holds
    every frame this call would draw, in the same field and size.
    """
    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    case = params.get("case", "")
    snaps, times = snapshot_times(run_dir)
    if not snaps:
        raise CaseError(f"{run_dir} has no snapshots")
    pick = frame_pick(len(snaps), max_frames)
    if (recorded is not None and recorded.dpi == dpi and (field is None or field == recorded.field)
            and all(int(k) in recorded.pixels for k in pick)):
        return recorded.write(run_dir, pick, fps=fps, fmt=fmt)
    frames = [read_snapshot(snaps[k]) for k in pick]
    first = frames[0][2]
    name = field or default_field(case, first)
    field_values(first, name)  # fails early, with the list of fields, on a wrong name
    everything = np.concatenate([field_values(f, name)[f["kind"] == FLUID] for _, _, f in frames])
    recorder = FrameRecorder(params, summary, name, _limits(everything, 1.0, 99.0), dpi=dpi)
    for k, (t, _, f) in zip(pick, frames):
        recorder.add(int(k), t, f)
    return recorder.write(run_dir, pick, fps=fps, fmt=fmt)


