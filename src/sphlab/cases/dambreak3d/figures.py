"""Figures of a 3D dam-break run: the four water heights and the eight pressures over MARIN's
measured signals (both as 10 ms means, with each sensor's NRMSE), and the flow in perspective at
t = 0.4, 1, 2 and 4 s.

The 3D view is a Matplotlib ``mplot3d`` scatter of the fluid particles coloured by speed, with
the tank and the box drawn as edges. Matplotlib is already the project's figure library; PyVista
would draw a shaded free surface, but it brings VTK (a large wheel) and needs an
off-screen OpenGL on a fresh machine, for a picture that the particles already show.
"""

from __future__ import annotations

import math
from itertools import product
from pathlib import Path

import numpy as np

from ...io.run_folder import load_run, read_probe, snapshot_times
from ...io.snapshots import read_snapshot
from ...particles import FLUID
from ...post.presentation import Presentation
from ...reference import spheric2

VIEW_TIMES = (0.4, 1.0, 2.0, 4.0)
CAPTIONS = {
    "heights.png": "Water heights H1-H4 against time: MARIN's measurements (Kleefsman et al. 2005, black) and "
                   "sphlab (blue), both as 10 ms means; NRMSE = RMS difference / measured range.",
    "pressures.png": "Pressures P1-P4 (front face of the box, bottom to top) and P5-P8 (top face, front to back): "
                     "measured (black) and sphlab (blue), 10 ms means, with each sensor's NRMSE.",
    "view3d.png": "The water in perspective at t = 0.4, 1, 2 and 4 s (the snapshots nearest them), coloured by "
                  "speed from 0 to √(2 g H); the tank and the box as edges.",
}


def figures(run_dir: Path) -> list[Path]:
    """The heights and pressures against the measured ones; the 3D view."""
    return signals_figure(run_dir) + view_figure(run_dir)


def signals_figure(run_dir: Path) -> list[Path]:
    """``plots/heights.png`` and ``plots/pressures.png`` (none for a run without its probes)."""
    from ...post.plotting import plt, save_png  # matplotlib: only when figures are drawn

    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    metrics = summary.get("metrics", {})
    out = []
    for table, sensors, unit, scale, shape in (("heights", spheric2.HEIGHTS, "m", 1.0, (2, 2)),
                                               ("pressures", spheric2.PRESSURES, "kPa", 1e-3, (2, 4))):
        path = run_dir / "probes" / f"{table}.csv"
        if not path.is_file():
            continue
        series = read_probe(path)
        t_end = float(series["t"][-1])
        t_max = min(t_end, spheric2.T_COMPARE)
        fig, axes = plt.subplots(*shape, figsize=(4.2 * shape[1], 3.2 * shape[0]), squeeze=False,
                                 constrained_layout=True)
        for ax, name in zip(axes.ravel(), sensors):
            centres = (np.arange(int(np.floor(t_max / spheric2.WINDOW + 1e-9))) + 0.5) * spheric2.WINDOW
            t_m, y_m = spheric2.measured(name)
            ax.plot(centres, scale * spheric2.window_means(t_m, y_m, t_max), "k-", lw=1.0, label="measured")
            ax.plot(centres, scale * spheric2.window_means(series["t"], series[name], t_max), "C0-", lw=1.0,
                    label="sphlab")
            score = metrics.get(f"nrmse_{name}")
            ax.set_title(name + (f" (NRMSE {score:.3f})" if isinstance(score, float) and math.isfinite(score) else ""))
            ax.set_xlabel("t (s)")
            ax.set_ylabel(f"{name} ({unit})")
            ax.grid(True, alpha=0.3)
        axes.ravel()[0].legend()
        fig.suptitle(f"SPHERIC Test 2, dx = {params['geometry.dx']:g} m: {table} against Kleefsman et al. (2005)")
        out.append(save_png(fig, run_dir / "plots" / f"{table}.png"))
    return out


def box_edges(origin, size):
    """The 12 edges of a box as pairs of corners."""
    corners = [np.add(origin, np.multiply(c, size)) for c in product((0, 1), repeat=3)]
    return [(a, b) for i, a in enumerate(corners) for b in corners[i + 1:]
            if np.count_nonzero(np.abs(a - b) > 1e-12) == 1]


def view_figure(run_dir: Path) -> list[Path]:
    """``plots/view3d.png``: the fluid particles in perspective at :data:`VIEW_TIMES`."""
    from ...post.plotting import plt, save_png

    run_dir = Path(run_dir)
    params, _ = load_run(run_dir)
    snaps, times = snapshot_times(run_dir)
    if not len(times):
        return []
    wanted = [t for t in VIEW_TIMES if t <= times[-1] + 1e-9] or [float(times[-1])]
    v_max = speed_scale(params, {}, "speed")[1]
    tank = (params["geometry.tank_length"], params["geometry.tank_width"], params["geometry.tank_height"])
    box = ((params["geometry.box_x"], params["geometry.box_y"], 0.0),
           (params["geometry.box_length"], params["geometry.box_width"], params["geometry.box_height"]))
    fig = plt.figure(figsize=(12, 8.4), constrained_layout=True)
    scatter = None
    for k, t_wanted in enumerate(wanted):
        t, _, fields = read_snapshot(snaps[int(np.argmin(np.abs(times - t_wanted)))])
        fluid = fields["kind"] == FLUID
        x = fields["x"][fluid]
        speed = np.linalg.norm(fields["v"][fluid], axis=1)
        ax = fig.add_subplot(2, 2, k + 1, projection="3d")
        for a, b in box_edges((0.0, 0.0, 0.0), tank) + box_edges(*box):
            ax.plot(*zip(a, b), color="0.4", lw=0.7)
        scatter = ax.scatter(x[:, 0], x[:, 1], x[:, 2], c=speed, cmap="viridis", vmin=0.0, vmax=v_max, s=1.0,
                             depthshade=False, linewidths=0)
        ax.set_box_aspect(tank)
        ax.view_init(elev=28, azim=-62)
        ax.set_xlim(0, tank[0])
        ax.set_ylim(0, tank[1])
        ax.set_zlim(0, tank[2])
        ax.set_title(f"t = {t:.2f} s")
        ax.set_xticks(np.arange(0.0, tank[0] + 1e-9, 1.0))
        ax.set_yticks([0.0, tank[1]])
        ax.set_zticks([0.0, tank[2]])
    if scatter is not None:
        fig.colorbar(scatter, ax=fig.axes, shrink=0.5, label="speed (m/s)")
    fig.suptitle(f"SPHERIC Test 2, dx = {params['geometry.dx']:g} m")
    return [save_png(fig, run_dir / "plots" / "view3d.png")]


def speed_scale(params: dict, info: dict, field: str) -> tuple[float, float] | None:
    """The animation's colour scale for the speed, known before the run (that of the 3D view):
    0 to sqrt(2 g H), the speed of a free fall from the column's height H."""
    if field != "speed":
        return None
    return 0.0, math.sqrt(2.0 * params["physics.gravity"] * params["geometry.column_height"])


PRESENTATION = Presentation(figures=figures, figure_parts=(signals_figure, view_figure), default_field="speed",
                            marker="o", animated=True, captions=CAPTIONS, animation_limits=speed_scale)
