"""Validation runs: each case against its analytical or experimental reference.

These are the acceptance tests of the three cases. Every comparison with a reference goes
through the acceptance table of :mod:`sphlab.validate` (the tolerances the docs state and
``sphlab validate`` applies): no tolerance is typed twice. ``sphlab validate`` itself runs here
through the command line, in full: the plate to steady state, the tank for its 5 s, the dam
break to 0.3 s.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sphlab
from sphlab.io import list_snapshots, read_particles
from sphlab.io.snapshots import read_snapshot
from sphlab.particles import FLUID
from sphlab.reference.hydrostatic import tait_density
from sphlab.validate import ACCEPTANCE, CASE_NAMES, check_run, check_summary, format_table

pytestmark = pytest.mark.slow

SPHLAB = [sys.executable, "-c", "import sys; from sphlab.cli import main; sys.exit(main(sys.argv[1:]))"]


def run_case(tmp_path_factory, name, **overrides):
    overrides.setdefault("output.plots", False)
    overrides.setdefault("output.vtk", False)
    case = sphlab.load_case(name, overrides=overrides)
    out = tmp_path_factory.mktemp(name)
    return sphlab.run(case, out=out / "run")


def assert_accepted(result) -> None:
    """The run passes every applicable row of the acceptance table."""
    checks = check_summary({"case": result.case.name, **result.case.params}, result.summary)
    assert checks, "no acceptance criteria apply"
    assert all(c.passed for c in checks), "\n" + format_table(checks)


PAPER_CASES = ("plate", "tank", "dambreak")
"""The cases validated here at full length; the 3D dam break's 6 s take minutes, so its quick
form runs in tests/test_dambreak3d.py, and its full run (``sphlab validate dambreak3d``) is
measured in docs/dambreak3d.md."""


@pytest.fixture(scope="module")
def validated(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """``sphlab validate plate tank dambreak -o DIR``: the paper's cases at their reference
    settings, full length, in a process of its own (the run folders stay for the tests below)."""
    out = tmp_path_factory.mktemp("validate") / "runs"
    done = subprocess.run([*SPHLAB, "validate", *PAPER_CASES, "-o", str(out), "--quiet"], capture_output=True, text=True,
                          timeout=3600)
    return out, done


def test_sphlab_validate_passes_every_case(validated):
    out, done = validated
    assert done.returncode == 0, done.stdout + done.stderr
    assert "all checks pass" in done.stdout and "quick" not in done.stdout
    table = done.stdout.splitlines()
    assert set(CASE_NAMES) == set(PAPER_CASES) | {"dambreak3d"}
    for case in PAPER_CASES:
        checks = check_run(out / case)  # the table applied again to the run folder
        assert checks and all(c.passed for c in checks), format_table(checks)
        assert {c.metric for c in checks} == {c.metric for c in ACCEPTANCE[case]}
        for c in checks:  # each one printed as a passing row
            assert any(line.split()[:2] == [case, c.metric] and line.rstrip().endswith("pass") for line in table), c
        assert (out / case / "report.html").is_file()


def summary_of(run_dir: Path) -> dict:
    return json.loads((run_dir / "summary.json").read_text())


# -- plate (paper section 4.1) --------------------------------------------------------------------

def test_plate_layered_reaches_steady_state(validated):
    out, _ = validated
    s = summary_of(out / "plate")
    m = s["metrics"]
    assert s["status"] == "ok" and m["reference"] == "steady Fourier series"
    # Steady state is reached (max |dT/dt| below steady.tol) before t_end: the slowest mode decays
    # as exp(-2 pi^2 t), from 100 °C to the 0.1 °C/s of steady.tol in about 0.4-0.5 s (the paper:
    # t = 0.431 s).
    assert m["t_steady"] is not None and 0.3 < m["t_steady"] < 0.6
    # The largest error sits where the 100 °C wall meets a 0 °C wall (a discontinuity the series
    # resolves only in the limit): it must be near a top corner.
    x, y = m["where_max_error"]
    assert y > 0.9 and (x < 0.1 or x > 0.9)


def test_plate_contour_is_the_papers_larger_error(tmp_path_factory, validated):
    out, _ = validated
    layered = summary_of(out / "plate")["metrics"]
    result = run_case(tmp_path_factory, "plate", **{"geometry.np": 50, "boundary.virtual": "contour"})
    m = result.metrics
    assert m["t_steady"] is not None
    assert math.isfinite(m["max_abs_error"])
    # The paper's contour arrangement leaves the kernel support truncated at the walls: its error
    # is several degrees, far above the layered arrangement's (that is the point of the option),
    # and it fails the acceptance tolerance that the layered ghosts meet.
    assert m["max_abs_error_interior"] > 5 * layered["max_abs_error_interior"]
    assert not all(c.passed for c in check_summary({"case": "plate", **result.case.params}, result.summary))


# -- tank (paper section 4.2) ---------------------------------------------------------------------

def test_tank_standard_form_holds_still_water_for_5_s(validated):
    """The full run of `sphlab validate` (not --quick): 5 s, metrics averaged over the last 0.5 s."""
    out, _ = validated
    s = summary_of(out / "tank")
    assert s["status"] == "ok"
    assert s["t_end"] == pytest.approx(sphlab.load_case("tank").params["time.t_end"]) == pytest.approx(5.0)
    # the water stayed at rest: the last state's particles are where they started, to the
    # displacement the acceptance table allows (checked above), and the free surface too
    assert abs(s["metrics"]["free_surface_drop"]) < 0.5 * s["info"]["dx"]


def test_tank_modified_pressure_relaxes_to_hydrostatic(tmp_path_factory):
    """The paper's modified pressure (eqs. 15-18): gravity is in the pressure, P = p - rho0 g (H - y),
    so P = 0 is the still tank. Start it out of equilibrium instead: the fundamental acoustic mode
    of the column, P = A cos(pi y / 2H) (zero at the free surface, flat at the floor), with
    A = 0.05 rho0 g H. The known evolution: the wave rings down and P relaxes to zero, so the
    physical pressure P + rho0 g (H - y) must come back to hydrostatics within the acceptance
    tolerance, from an initial error above it (RMS 0.05 / sqrt(2) = 0.035 of rho0 g H against
    0.02). An implementation that keeps gravity in the momentum equation too, adds the offset
    with the wrong sign or has no pressure force in this form stays at or above the initial error.

    np = 25, 0.6 s at the paper's dt = 1e-4 s (the metrics average the last 0.5 s)."""
    n, depth = 25, 1.0
    case = sphlab.load_case("tank", overrides={"physics.pressure_form": "modified", "geometry.np": n,
                                               "time.t_end": 0.6, "time.dt": 1e-4, "output.every": 0.6,
                                               "output.plots": False, "output.vtk": False})
    p, prm = case.particles, case.scheme.params
    fluid = p.kind == FLUID
    rho0_g_h = prm.rho0 * case.params["physics.gravity"] * depth
    P = 0.05 * rho0_g_h * np.cos(np.pi * p.x[fluid, 1] / (2 * depth))
    p.p[fluid] = P
    p.rho[fluid] = tait_density(P, rho0=prm.rho0, B=prm.b, gamma=prm.gamma)
    p.m[fluid] = p.rho[fluid] * (depth / n) ** 2
    result = sphlab.run(case, out=tmp_path_factory.mktemp("tank-modified") / "run")
    assert result.summary["status"] == "ok"

    probes = np.genfromtxt(result.run_dir / "probes" / "tank.csv", delimiter=",", names=True)
    assert probes["t"][0] == 0.0
    criteria = {c.metric: c for c in check_summary({"case": "tank", **case.params}, result.summary)}
    limit = criteria["pressure_l2_rel_error"].limit
    # the start is out of equilibrium (RMS of 0.05 cos over the depth: 0.035, to the lattice sum)
    assert probes["pressure_l2_rel_error"][0] == pytest.approx(0.05 / math.sqrt(2), rel=0.05)
    assert probes["pressure_l2_rel_error"][0] > limit
    # ... and relaxes to hydrostatics, at rest. The acceptance table's displacement row for this
    # form (1e-9 m: a tank started at rest must not move at all) does not apply to a start that
    # moves the water by construction; every other row does.
    for metric in ("pressure_l2_rel_error", "bottom_pressure_rel_error", "max_speed"):
        assert criteria[metric].passed, "\n" + format_table(list(criteria.values()))
    # the physical pressure of the last snapshot, field p_total, against rho0 g (H - y) directly
    t_last, _, last = read_snapshot(list_snapshots(result.run_dir)[-1])
    assert t_last == pytest.approx(0.6)
    fl = last["kind"] == FLUID
    exact = rho0_g_h * (depth - last["x"][fl, 1]) / depth
    assert np.sqrt(np.mean((last["p_total"][fl] - exact) ** 2)) / rho0_g_h < limit


# -- dam break (paper section 4.3) ----------------------------------------------------------------

def inside_tank(run_dir: Path, params: dict) -> bool:
    """Fluid particle centres of the final snapshot within half a spacing of the walls (floor
    y = 0, walls x = 0 and L). Meaningful for dummy wall particles, which hold the water by
    pressure and can leak; collision walls put every particle back inside by construction."""
    dx, length = params["geometry.dx"], params["geometry.tank_length"]
    _, p = read_particles(list_snapshots(run_dir)[-1])
    x = p.x[p.kind == FLUID]
    return bool(np.all(x[:, 0] > -0.5 * dx) and np.all(x[:, 0] < length + 0.5 * dx)
                and np.all(x[:, 1] > -0.5 * dx))


def test_dambreak_default_follows_martin_moyce(validated):
    """The dam break of `sphlab validate` (the defaults): the front against Martin & Moyce, through
    the acceptance table (above); here what the table does not see."""
    out, _ = validated
    s = summary_of(out / "dambreak")
    m = s["metrics"]
    assert s["status"] == "ok" and s["t_end"] == pytest.approx(0.3)
    assert m["front_rmse_points"] >= 10  # the RMSE is over at least 10 measured points (T <= 2.5)
    params = sphlab.load_case(out / "dambreak" / "case.toml").params
    assert params["boundary.type"] == "particles" and inside_tank(out / "dambreak", params)
    front = np.loadtxt(out / "dambreak" / "probes" / "front.csv", delimiter=",", skiprows=1)
    assert np.all(np.diff(front[:, 0]) <= 0.005 + 1e-12)  # probed at least every 5 ms


PAPER_SQUARE_GAP = (
    "the paper's preset (collision walls, no density diffusion) puts the square column's front at "
    "an RMSE of about 0.21 in Z against Martin & Moyce (T <= 2.5), above the 0.15 of the acceptance "
    "table; strict: this fails as soon as the preset meets the table, so that the mark goes")


@pytest.mark.parametrize("preset,height", [
    ("modern", 0.228),
    pytest.param("paper", 0.114, marks=pytest.mark.xfail(strict=True, reason=PAPER_SQUARE_GAP)),
    ("paper", 0.228),
])
def test_dambreak_presets_and_columns_follow_martin_moyce(tmp_path_factory, preset, height):
    """The paper's preset (collision walls, CSPM, free surface at p = 0, dt = 1e-5 s) and the tall
    column (n^2 = 2, against Martin & Moyce's n^2 = 2 series) at the acceptance tolerance."""
    result = run_case(tmp_path_factory, "dambreak", preset=preset, **{"geometry.column_height": height})
    assert result.summary["status"] == "ok"
    assert result.summary["t_end"] == pytest.approx(0.3)
    assert result.metrics["martin_moyce_series"].startswith(f"n2 = {1 if height < 0.15 else 2},")
    assert result.metrics["front_rmse_points"] >= 10
    assert_accepted(result)
    if result.case.params["boundary.type"] == "particles":
        assert inside_tank(result.run_dir, result.case.params)
