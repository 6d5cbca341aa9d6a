"""The 3D still-water tank (``sphlab run tank --set geometry.dim=3``): its pressure against
hydrostatics, and its outputs (ParaView files with z, figures, the CSV export's z column)."""

from __future__ import annotations

import meshio
import numpy as np

import sphlab
from sphlab.io.export import export_csv, read_pvd
from sphlab.particles import FLUID


def test_still_water_in_a_3d_basin_follows_hydrostatics_and_stays_at_rest(tmp_path):
    """The 3D tank (20 particles over the 1 m depth, 2 s, the quintic spline at h = dx that
    ``physics.kernel = "auto"`` picks in 3D): the pressure follows rho0 g (H - z) through the
    equation of state, RMS error below 1 % of rho0 g H and the floor's mean below 1.5 % (the 2D
    tank's limits; measured 0.09 % and 0.18 %), and no particle moves by more than 0.1 dx
    (measured 0.014 dx; with the cubic spline, 1.4 dx: the edges' motion this guards against)
    or faster than 1e-3 sqrt(g H) = 3.1 mm/s (measured 0.4 mm/s)."""
    case = sphlab.load_case("tank", overrides={"geometry.dim": 3, "geometry.np": 20, "time.t_end": 2.0,
                                               "output.plots": False, "output.vtk": False})
    assert case.info["kernel"] == "quintic_spline" and abs(case.info["h_over_dx"] - 1.0) < 1e-12
    result = sphlab.run(case, out=tmp_path / "run")
    metrics = result.summary["metrics"]
    assert result.summary["status"] == "ok"
    assert metrics["pressure_l2_rel_error"] < 0.01
    assert metrics["bottom_pressure_rel_error"] < 0.015
    assert metrics["max_displacement_dx"] < 0.1
    assert metrics["max_speed"] < 1e-3 * np.sqrt(9.81 * 1.0)


def test_the_3d_tank_writes_its_figures_paraview_files_with_z_and_a_z_column(tmp_path):
    case = sphlab.load_case("tank", overrides={"geometry.dim": 3, "geometry.np": 6, "time.t_end": 0.05,
                                               "output.every": 0.05})
    result = sphlab.run(case, out=tmp_path / "run")
    run_dir = result.run_dir
    assert result.summary["status"] == "ok"
    assert sorted(f.name for f in (run_dir / "plots").glob("*.png"))  # the case's figures
    entries = read_pvd(run_dir / "export" / "snapshots.pvd")
    assert len(entries) == 2
    mesh = meshio.read(entries[-1][1])
    p = case.particles
    np.testing.assert_array_equal(mesh.points, p.x)  # x, y and z as the particles have them
    assert np.ptp(mesh.points[p.kind == FLUID, 2]) > 0.5  # the water's height is along z
    assert mesh.point_data["velocity"].shape == (p.n, 3)
    paths = export_csv(run_dir)
    header = paths[-1].read_text().splitlines()[1]
    assert header.startswith("x,y,z,kind,vx,vy,vz,")
