"""Figures of a dam-break run: pressure and speed at t = 0.1, 0.2 and 0.3 s; the surge front Z(T)
and the residual height H(tau) over Martin & Moyce's (1952) points; the animation's settings."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...io.run_folder import load_run, read_probe, snapshot_times
from ...io.snapshots import read_snapshot
from ...particles import FLUID
from ...post.presentation import Presentation
from ...reference import martin_moyce

CAPTIONS = {
    "fields.png": "Particles coloured by pressure (left, from 0 to ρ0 g H, the column's hydrostatic pressure at "
                  "its foot at t = 0) and speed (right, from 0 to √(2 g H), a free fall from the column's height H) "
                  "at t = 0.1, 0.2 and 0.3 s; wall particles in grey.",
    "front_height.png": "Left: surge front Z = x/a against T = n t √(g/a). Right: residual column height "
                        "H = η/(n² a) at the left wall against τ = t √(g/a). Circles: Martin & Moyce (1952).",
}


def figures(run_dir: Path) -> list[Path]:
    """Pressure and speed at t = 0.1, 0.2, 0.3 s; front Z(T) and height H(tau) against Martin & Moyce."""
    return fields_figure(run_dir) + front_height_figure(run_dir)


def fields_figure(run_dir: Path) -> list[Path]:
    """Pressure and speed at t = 0.1, 0.2 and 0.3 s (``plots/fields.png``)."""
    from ...post.animation import cached_panel
    from ...post.plotting import DPI, field_values, save_pixels  # matplotlib: only when figures are drawn

    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    info = summary.get("info", {})
    snaps, times = snapshot_times(run_dir)
    wanted = [t for t in (0.1, 0.2, 0.3) if len(times) and t <= times[-1] + 1e-9] or [float(times[-1])]
    rows = [read_snapshot(snaps[int(np.argmin(np.abs(times - tw)))]) for tw in wanted]
    # one colour scale per column, so that the rows compare, and known before the run (the same for
    # every run of a column: runs compare too): each panel is painted from the arrays into a
    # background Matplotlib draws once per column, at fixed margins, and which the cache keeps for
    # the next run (post.animation.cached_panel): six Matplotlib scatters cost many times more
    columns = [("p", "pressure", pressure_scale(params, info)),
               ("speed", "speed", speed_scale(params, info, "speed") or (0.0, 1.0))]
    first = rows[0][2]
    painters = [cached_panel(dict(params, case="dambreak"), summary, first, name, limits, dpi=DPI,
                             width=7.5, title=f"{word}, t = {rows[0][0]:.3g} s")
                for name, word, limits in columns]
    picture = []
    for t, _, fields in rows:
        fluid = fields["kind"] == FLUID
        picture.append(np.concatenate([painter.paint(fields["x"][fluid], field_values(fields, name)[fluid],
                                                     f"{word}, t = {t:.3g} s")
                                       for painter, (name, word, _) in zip(painters, columns)], axis=1))
    return [save_pixels(np.concatenate(picture, axis=0), run_dir / "plots" / "fields.png")]


def front_height_figure(run_dir: Path) -> list[Path]:
    """The surge front Z(T) and the residual height H(tau) over Martin & Moyce's points
    (``plots/front_height.png``; none for a run without its probes)."""
    from ...post.plotting import plt, save_png  # matplotlib: only when figures are drawn

    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    info = summary.get("info", {})
    a = info.get("column_width", params["geometry.column_width"])
    n2 = info.get("n2", params["geometry.column_height"] / params["geometry.column_width"])
    n2_data = 1 if n2 < 1.5 else 2
    g = params["physics.gravity"]
    if not ((run_dir / "probes" / "front.csv").is_file() and (run_dir / "probes" / "height.csv").is_file()):
        return []  # no probes (a run that stopped early): no front and height figure
    front = read_probe(run_dir / "probes" / "front.csv")
    height = read_probe(run_dir / "probes" / "height.csv")
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    # fixed margins (two line plots, labels of known length): no constrained layout to compute
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.11, top=0.86, wspace=0.18)
    T_data, Z_data = martin_moyce.surge_front(n2_data)
    axes[0].plot(T_data, Z_data, "ko", mfc="none", label=f"Martin & Moyce (1952), n² = {n2_data}")
    axes[0].plot(martin_moyce.front_time(front["t"], width=a, n2=n2, g=g), front["x"] / a, "C0-", label="sphlab")
    rmse = summary.get("metrics", {}).get("front_rmse_vs_martin_moyce_T2.5")
    title = "surge front" + (f" (RMS ΔZ for T ≤ 2.5: {rmse:.3f})" if isinstance(rmse, float) else "")
    axes[0].set_xlabel("T = n t √(g/a)")
    axes[0].set_ylabel("Z = x / a")
    axes[0].set_title(title, y=1.0)
    axes[0].legend()
    tau_data, H_data = martin_moyce.residual_height(n2_data)
    axes[1].plot(tau_data, H_data, "ko", mfc="none", label=f"Martin & Moyce (1952), n² = {n2_data}")
    axes[1].plot(martin_moyce.height_time(height["t"], width=a, g=g), height["h"] / (n2 * a), "C1-",
                 label="sphlab")
    axes[1].set_xlabel("τ = t √(g/a)")
    axes[1].set_ylabel("H = η / (n² a)")
    axes[1].set_title("residual column height at the left wall", y=1.0)
    axes[1].legend()
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"dam break, a = {a:.4g} m, n² = {n2:.3g}, {params['physics.kernel']}, preset {params.get('preset')}")
    return [save_png(fig, run_dir / "plots" / "front_height.png")]


def tank_frame(params: dict, dx: float):
    """The axes of the dam break's pictures: the whole tank, up to 1.6 column heights."""
    pad = dx
    top = 1.6 * params.get("geometry.column_height", 0.0)
    return (-pad - 3 * dx, params["geometry.tank_length"] + pad + 3 * dx), (-pad - 3 * dx, top)


def column_height(params: dict, info: dict) -> float:
    """The water column's height H (m): the built column's (``info``), else the case's key."""
    return float(info.get("column_height", params.get("geometry.column_height", 0.0)) or 0.0)


def pressure_scale(params: dict, info: dict) -> tuple[float, float]:
    """The fields figure's pressure scale: 0 to rho0 g H, the hydrostatic pressure at the foot of
    the column at t = 0 (the collapsing water stays below it, but for the impacts on a wall)."""
    top = params["physics.rho0"] * params["physics.gravity"] * column_height(params, info)
    return 0.0, float(top) if top > 0 else 1.0


def speed_scale(params: dict, info: dict, field: str) -> tuple[float, float] | None:
    """The animation's colour scale for the speed, known before the run: 0 to sqrt(2 g H), the
    speed of a free fall from the column height H (the flow stays below it)."""
    height = column_height(params, info)
    if field != "speed" or not height:
        return None
    return 0.0, float(math.sqrt(2.0 * params["physics.gravity"] * height))


PRESENTATION = Presentation(figures=figures, figure_parts=(fields_figure, front_height_figure), default_field="speed",
                            marker="o", animated=True, captions=CAPTIONS, frame_limits=tank_frame,
                            animation_limits=speed_scale)
