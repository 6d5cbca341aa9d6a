"""SPHERIC Test 2 (``sphlab run dambreak3d``): the measured data as shipped, the gauges against
exact values on water at rest, the comparisons, and the coarse form of the case against the
measurements."""

from __future__ import annotations

import json

import numpy as np
import pytest

import sphlab
from sphlab.cases.dambreak3d.sensors import DRY_FRACTION, face_pressures, line_heights
from sphlab.kernels import get_kernel
from sphlab.reference import spheric2

QUINTIC = get_kernel("quintic_spline")


def test_the_measured_signals_carry_the_workbook_labels():
    """H3 (nearest the water) is wet first, then H2, then H1 behind the box (the copies with H1 and
    H3 swapped fail here); the P1 impact and the wetting times are those the SPHERIC data give
    (0.194, 0.358, 0.918 s; P1's 10 ms mean peaks at 10.1-10.2 kPa near 0.418 s)."""
    measured = spheric2.measured_summary()
    assert measured["wet_t_H3"] == pytest.approx(0.194, abs=1e-3)
    assert measured["wet_t_H2"] == pytest.approx(0.358, abs=1e-3)
    assert measured["wet_t_H1"] == pytest.approx(0.918, abs=1e-3)
    assert measured["p1_peak_Pa"] == pytest.approx(10.15e3, rel=0.01)
    assert measured["p1_peak_t"] == pytest.approx(0.418, abs=0.003)
    t, h4 = spheric2.measured("H4")
    assert h4[0] == pytest.approx(0.5467, abs=1e-4)  # H4 stands in the column at t = 0
    assert t[-1] == pytest.approx(7.394, abs=1e-3) and len(t) == 7395
    with pytest.raises(ValueError, match="P9"):
        spheric2.measured("P9")


def test_the_measured_signals_read_the_same_values_by_either_reader():
    """The fast reader of the measured signals (``read_numbers``, numpy.loadtxt) gives every
    value of the general one (``read_table``, numpy.genfromtxt), for all twelve sensors."""
    from sphlab.reference._data import read_numbers, read_table
    for sensor in spheric2.SENSORS:
        name = f"spheric2_kleefsman2005_{sensor}.csv"
        fast, table = read_numbers(name), read_table(name)
        assert list(fast) == list(table.dtype.names)
        for column, values in fast.items():
            assert values.dtype == np.float64 and np.array_equal(values, table[column].astype(float)), column


def test_nrmse_is_zero_on_the_measurement_and_grows_with_a_shift():
    """The NRMSE of the measured signal against itself is 0; of the signal 10 % too large it is
    0.1 times its RMS over its range; a copy late by 50 ms scores worse than one late by 10 ms."""
    t, y = spheric2.measured("H2")
    assert spheric2.nrmse("H2", t, y) == 0.0
    means = spheric2.window_means(t, y, spheric2.T_COMPARE)
    expected = 0.1 * np.sqrt(np.mean(means ** 2)) / np.ptp(means)
    assert spheric2.nrmse("H2", t, 1.1 * y) == pytest.approx(expected, rel=1e-9)
    assert spheric2.nrmse("H2", t + 0.05, y) > spheric2.nrmse("H2", t + 0.01, y) > 0.0
    assert spheric2.nrmse("H2", t, y, t_max=0.01) is None  # one window: no range to divide by


def test_window_means_and_peak_on_a_known_signal():
    """A 5 ms spike of 1 kPa sampled at 1 kHz peaks at half of it in 10 ms means (give or take a
    sample at a window's edge: 12 %), where the window covers it; window means of a ramp are
    the ramp at the mean time of each window's samples."""
    t = np.arange(1000) * 1e-3
    y = np.zeros(1000)
    y[400:405] = 1000.0
    value, when = spheric2.peak(t, y, t_max=1.0)
    assert value == pytest.approx(500.0, rel=0.12) and 0.396 <= when <= 0.405
    means = spheric2.window_means(t, 2.0 * t, 0.1)
    assert means == pytest.approx(2.0 * (np.arange(10) * 0.01 + 0.0045), abs=1e-12)


def layer(depth: float, dx: float, side: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    """Particles of a lattice filling [0, side]^2 x [0, depth] (cell centres) and their volumes."""
    nx, nz = int(round(side / dx)), int(round(depth / dx))
    axes = np.meshgrid((np.arange(nx) + 0.5) * dx, (np.arange(nx) + 0.5) * dx, (np.arange(nz) + 0.5) * dx,
                       indexing="ij")
    x = np.column_stack([a.ravel() for a in axes])
    return x, np.full(len(x), dx ** 3)


@pytest.mark.parametrize("depth", [0.02, 0.1, 0.24])
def test_a_height_gauge_reads_the_depth_of_a_still_layer(depth):
    """A gauge in the middle of a still layer reads its depth: the line integral of the volume
    fraction through the floor is the layer's volume per area, exactly up to the lattice's
    quadrature of the kernel (measured 1e-5 relative at dx = h = 2 cm; the test allows 1 %).
    A gauge outside the water (0.2 m beyond the layer's edge, beyond the support) reads 0."""
    dx = 0.02
    x, volume = layer(depth, dx)
    gauges = np.array([[0.3, 0.3], [0.3 + 0.01, 0.3 - 0.007], [0.8, 0.3]])
    heights = line_heights(x, volume, gauges, dx, QUINTIC.radius(dx), QUINTIC.code)
    assert heights[:2] == pytest.approx([depth, depth], rel=0.01)
    assert heights[2] == 0.0


def test_a_pressure_sensor_on_a_face_reads_the_hydrostatic_pressure():
    """Under water at rest with p = rho g (D - z), a sensor on the floor (z = 0) or on a wall reads
    rho g (D - z_sensor): Adami's extrapolation is exact on a hydrostatic field (within 1e-9 of
    rho g D); without its gravity term it would read the mean of the particles' pressures, about
    rho g h/3 less (the test fails with the term's sign flipped). A sensor far from the water
    (fluid fraction below DRY_FRACTION) reads 0, a negative pressure is kept."""
    dx, depth, rho, g = 0.02, 0.3, 1000.0, 9.81
    x, volume = layer(depth, dx)
    p = rho * g * (depth - x[:, 2])
    sensors = np.array([[0.3, 0.3, 0.0], [0.0, 0.3, 0.1], [0.3, 0.3, 0.9]])
    read = face_pressures(x, p, np.full(len(x), rho), volume, sensors, -g, dx, QUINTIC.radius(dx), QUINTIC.code,
                          DRY_FRACTION)
    assert read[:2] == pytest.approx([rho * g * depth, rho * g * (depth - 0.1)], abs=1e-9 * rho * g * depth)
    assert read[2] == 0.0
    tension = face_pressures(x, p - 5000.0, np.full(len(x), rho), volume, sensors[:1], -g, dx, QUINTIC.radius(dx),
                             QUINTIC.code, DRY_FRACTION)
    assert tension[0] == pytest.approx(rho * g * depth - 5000.0, abs=1e-6)


def test_the_case_is_built_as_specified():
    """The tank, the column and the box where SPHERIC puts them, every solid face half a spacing
    from its particles, the water's volume 1.228 x 1 x 0.55 m^3, the sensors on the box's faces."""
    case = sphlab.load_case("dambreak3d", overrides={"geometry.dx": 0.05})
    p, info = case.particles, case.info
    fluid = p.x[p.kind == 0]
    assert info["water_volume"] == pytest.approx(1.228 * 0.55, rel=1e-12)
    assert fluid[:, 0].min() > 1.992 and fluid[:, 0].max() < 3.22 and fluid[:, 2].max() < 0.55
    assert fluid[:, 0].min() - 1.992 == pytest.approx(0.5 * 1.228 / round(1.228 / 0.05), rel=1e-9)
    assert info["kernel"] == "wendland_c2" and info["h"] == pytest.approx(1.3 * 0.05)  # PySPH's kernel and h
    assert info["support_radius"] == pytest.approx(2.6 * 0.05)
    quintic = sphlab.load_case("dambreak3d", overrides={"geometry.dx": 0.05, "physics.kernel": "quintic_spline"})
    assert quintic.info["h"] == pytest.approx(0.05) and quintic.info["support_radius"] == pytest.approx(0.15)
    walls = p.x[p.kind != 0]
    box = walls[(walls[:, 2] > 0) & (walls[:, 0] > 0) & (walls[:, 0] < 3.22) & (walls[:, 1] > 0) & (walls[:, 1] < 1)]
    assert box[:, 0].min() > 0.6635 and box[:, 0].max() < 0.8245 and box[:, 2].max() < 0.161
    assert 0.8245 - box[:, 0].max() == pytest.approx(0.5 * 0.161 / round(0.161 / 0.05), rel=1e-9)
    assert [s[0] for s in info["sensors"][:4]] == pytest.approx([0.8245] * 4, abs=1e-12)
    assert [s[2] for s in info["sensors"][4:]] == pytest.approx([0.161] * 4, abs=1e-12)
    assert info["c0"] == pytest.approx(10 * np.sqrt(2 * 9.81 * 0.55))


@pytest.fixture(scope="module")
def coarse_run(tmp_path_factory):
    """The coarse form CI runs: dx = 5 cm, up to t = 0.6 s (the impact on P1 and the wetting of
    H3 and H2), with figures."""
    out = tmp_path_factory.mktemp("dambreak3d") / "run"
    case = sphlab.load_case("dambreak3d", overrides={"geometry.dx": 0.05, "time.t_end": 0.6, "output.vtk": True})
    return sphlab.run(case, out=out)


def test_the_coarse_form_meets_its_limits_against_the_measurements(coarse_run):
    """The coarse form against MARIN's data, with the limits of ``acceptance.py`` for a run
    shorter than 6 s (``sphlab validate dambreak3d --quick``). At dx = 5 cm, 11 particles over
    the column's height, the front arrives late: H3 is wet 0.057 s, H2 0.038 s and the P1 peak
    comes 0.034 s after the experiment's (measured); the limits are 0.08 s (H3, P1) and 0.06 s
    (H2, as in the full run). The heights' NRMSE up to 0.6 s (H2 0.10, H4 0.054 measured) must
    stay below 0.15 and 0.08. No water leaves the tank."""
    from sphlab.validate import check_run, format_table
    summary = coarse_run.summary
    assert summary["status"] == "ok"
    checks = check_run(coarse_run.run_dir)
    assert {c.metric for c in checks} >= {"wet_t_H3_error", "wet_t_H2_error", "p1_peak_t_error", "nrmse_H2",
                                          "nrmse_H4", "mass_lost"}
    assert all(c.passed for c in checks), format_table(checks)
    metrics = summary["metrics"]
    assert metrics["wet_t_H3"] < metrics["wet_t_H2"] < 0.6  # the front passes H3, then H2
    assert metrics["compared_up_to_s"] == pytest.approx(0.6)


def test_the_coarse_form_writes_its_probes_figures_and_paraview_files(coarse_run):
    """Probes every 1 ms (``t,H1..H4`` and ``t,P1..P8``), each read at the first step that
    reaches its millisecond, so less than the largest step after it (the CFL step C h / (c0 +
    max |v|) is at most C h / c0: 0.79 ms at dx = 5 cm), the figures, ParaView files with z and
    the box's particles."""
    import meshio
    from sphlab.io.export import read_pvd
    from sphlab.io.run_folder import read_probe
    run_dir = coarse_run.run_dir
    heights = read_probe(run_dir / "probes" / "heights.csv")
    pressures = read_probe(run_dir / "probes" / "pressures.csv")
    assert list(heights) == ["t", "H1", "H2", "H3", "H4"]
    assert list(pressures) == ["t"] + [f"P{i}" for i in range(1, 9)]
    assert np.array_equal(heights["t"], pressures["t"]) and len(heights["t"]) == 601
    late = heights["t"][1:-1] - 1e-3 * np.arange(1, 600)  # (the last row is the end, t = 0.6 s)
    info = coarse_run.summary["info"]
    largest_step = coarse_run.case.params["time.cfl"] * info["h"] / info["c0"]
    assert late.min() >= -1e-15 and late.max() < largest_step
    assert np.count_nonzero(late > 1e-6) > 300  # most rows after their millisecond: no step was cut for them
    assert heights["H4"][0] == pytest.approx(0.55, abs=0.01)  # H4 stands in the column
    assert np.all(heights["H1"][:100] == 0.0) and np.all(pressures["P1"][:100] == 0.0)  # dry before the front
    plots = {p.name for p in (run_dir / "plots").glob("*.png")}
    assert {"heights.png", "pressures.png", "view3d.png"} <= plots
    mesh = meshio.read(read_pvd(run_dir / "export" / "snapshots.pvd")[0][1])  # t = 0: no water at the box
    assert mesh.points.shape[1] == 3
    x = mesh.points
    box = (x[:, 0] > 0.6635) & (x[:, 0] < 0.8245) & (x[:, 1] > 0) & (x[:, 1] < 1) & (x[:, 2] > 0)  # not the side walls
    assert box.sum() == 3 * 8 * 3  # the box's particles: 3 x 8 x 3 cells at dx = 5 cm
    assert json.loads((run_dir / "summary.json").read_text())["metrics"]["mass_change"] == 0.0


def test_the_animation_shows_the_run_from_the_side(coarse_run):
    """The run's animation, and its first frame as the recorder paints it: seen from the side
    (x across, z up), the column stands at the far wall 0.55 m high with air above it, and the
    floor is drawn under the dry part of the tank, where the near side wall, if drawn, would
    cover everything. Each is checked over a patch of pixels two spacings or more from the
    water's and the walls' edges (the walls are squares with gaps between them): the share of
    grey pixels is over 30 % on the floor and none above it."""
    from matplotlib.colors import to_rgb

    from sphlab.io.run_folder import load_run
    from sphlab.io.snapshots import list_snapshots, read_snapshot
    from sphlab.post.animation import FrameRecorder
    from sphlab.post.plotting import WALL_COLOUR

    run_dir = coarse_run.run_dir
    assert len(list((run_dir / "plots").glob("animation.*"))) == 1
    params, summary = load_run(run_dir)
    t, _, fields = read_snapshot(list_snapshots(run_dir)[0])
    recorder = FrameRecorder(dict(params, case="dambreak3d"), summary, "speed", (0.0, 3.3))
    recorder.add(0, t, fields)
    frame, painter = recorder.pixels[0], recorder._painter

    def patch(image, x, z):
        (c0, r0), (c1, r1) = painter.to_pixels.transform([[x[0], z[0]], [x[1], z[1]]])
        rows = slice(painter.height - 1 - int(r1), painter.height - 1 - int(r0))
        return image[rows, int(c0):int(c1)].reshape(-1, 3).astype(int)

    grey = np.array([round(255 * c) for c in to_rgb(WALL_COLOUR)])
    grey_share = lambda pixels: float(np.mean(np.max(np.abs(pixels - grey), axis=1) <= 2))  # noqa: E731
    water = patch(frame, (2.3, 2.9), (0.15, 0.4))
    assert np.mean(np.any(water != patch(painter.background, (2.3, 2.9), (0.15, 0.4)), axis=1)) > 0.5
    assert np.array_equal(np.unique(patch(frame, (2.3, 2.9), (0.7, 0.9)), axis=0),
                          np.unique(patch(painter.background, (2.3, 2.9), (0.7, 0.9)), axis=0))  # air
    assert grey_share(patch(frame, (1.2, 1.8), (-0.12, -0.03))) > 0.3  # the floor
    assert grey_share(patch(frame, (1.2, 1.8), (0.2, 0.4))) == 0.0  # no side wall over the dry tank
