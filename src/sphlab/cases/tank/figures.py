"""Figures of a tank run: the pressure field beside the exact one, pressure against depth, and the
kinetic energy of the water against time."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...io.run_folder import load_run, read_probe
from ...io.snapshots import list_snapshots, read_snapshot
from ...particles import FLUID
from ...post.presentation import Presentation
from ...reference.hydrostatic import linear_hydrostatic_pressure, tait_hydrostatic_pressure

CAPTIONS = {
    "pressure.png": "Left: SPH pressure of the fluid particles (wall particles in grey). Middle: the exact "
                    "ρ0 g (H - y) on the same colour scale. Right: every particle's pressure against its depth "
                    "with the exact profile.",
    "kinetic_energy.png": "Kinetic energy of the fluid: water at rest should stay at rest; what is left is the "
                          "acoustic noise of the weakly compressible model, decaying under viscosity.",
}


def figures(run_dir: Path) -> list[Path]:
    """Pressure field beside the exact field, pressure against depth, kinetic energy against time."""
    from ...post.plotting import colour_limits, plt, save_png, scatter_particles, spacing  # matplotlib: only when figures are drawn

    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    t, _, fields = read_snapshot(list_snapshots(run_dir)[-1])
    fluid = fields["kind"] == FLUID
    pressure_key = "p_total" if "p_total" in fields else "p"
    depth = params["geometry.depth"]
    rho0, g = params["physics.rho0"], params["physics.gravity"]
    form = params["physics.pressure_form"]
    dx = spacing(summary, fields["x"][fluid])
    y = fields["x"][:, -1]  # the height: the last axis
    exact = {"p_exact": linear_hydrostatic_pressure(np.clip(depth - y, 0, None), rho0=rho0, g=g)}
    vmin, vmax = colour_limits(np.concatenate([fields[pressure_key][fluid], exact["p_exact"][fluid]]), 0, 100)

    fig, axes = plt.subplots(1, 3, figsize=(17, 5.2), layout="constrained")
    scatter_particles(axes[0], fields, pressure_key, "p (Pa)", vmin=vmin, vmax=vmax, dx=dx, marker="s")
    axes[0].set_title(f"SPH pressure, t = {t:.3g} s ({form} form)")
    scatter_particles(axes[1], {**fields, **exact}, "p_exact", "p (Pa)", vmin=vmin, vmax=vmax, dx=dx, marker="s")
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
    out = [save_png(fig, run_dir / "plots" / "pressure.png")]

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
    out.append(save_png(fig, run_dir / "plots" / "kinetic_energy.png"))
    return out


def physical_pressure(fields: dict) -> str | None:
    """The modified form stores P; ``p_total`` is the physical pressure."""
    return "p_total" if "p_total" in fields else None


PRESENTATION = Presentation(figures=figures, default_field="p", marker="s", captions=CAPTIONS,
                            field_for_fields=physical_pressure)
