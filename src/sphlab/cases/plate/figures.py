"""Figure of a plate run: the SPH temperature, the Fourier-series solution and the error map."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...io.run_folder import load_run
from ...io.snapshots import list_snapshots, read_snapshot
from ...particles import FLUID
from ...post.presentation import Presentation
from .case import PlateCase

CAPTIONS = {
    "temperature.png": "Left: SPH temperature of the real particles. Middle: the Fourier-series solution at the "
                       "same points. Right: the error T_SPH - T_series; it is largest at the two top corners, "
                       "where the side temperatures jump.",
}


def figures(run_dir: Path) -> list[Path]:
    """SPH temperature, the Fourier-series solution and the error map, side by side."""
    from ...post.plotting import plt, save_png  # matplotlib: only when figures are drawn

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
    return [save_png(fig, run_dir / "plots" / "temperature.png")]


PRESENTATION = Presentation(figures=figures, default_field="T", marker="s", captions=CAPTIONS)
