"""The 3D still-water tank (``sphlab run tank --set geometry.dim=3``): its pressure against
hydrostatics, and its outputs (ParaView files with z, figures, the CSV export's z column)."""

from __future__ import annotations

import meshio
import numpy as np

import sphlab
from sphlab.io.export import export_csv, read_pvd
from sphlab.particles import FLUID


def test_still_water_in_a_3d_basin_follows_hydrostatics(tmp_path):
    """The 3D tank (20 particles over the 1 m depth, 2 s): the pressure follows rho0 g (H - z)
    through the equation of state, RMS error below 1 % of rho0 g H and the floor's mean below
    1.5 %, the limits of the 2D tank (measured: 0.77 % and 0.77 %). (The particles at the basin's
    vertical edges still drift by about a particle spacing over 2 s, against 0.007 dx in 2D:
    that limit is not checked here.)"""
    case = sphlab.load_case("tank", overrides={"geometry.dim": 3, "geometry.np": 20, "time.t_end": 2.0,
                                               "output.plots": False, "output.vtk": False})
    result = sphlab.run(case, out=tmp_path / "run")
    metrics = result.summary["metrics"]
    assert result.summary["status"] == "ok"
    assert metrics["pressure_l2_rel_error"] < 0.01
    assert metrics["bottom_pressure_rel_error"] < 0.015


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
