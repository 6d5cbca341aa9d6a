"""The acceptance table (sphlab.validate) and the `sphlab validate` command."""

from __future__ import annotations

import json
import math

import pytest

from sphlab import validate
from sphlab.cli import main
from sphlab.config import CaseError


def _tank(form="standard", **metrics):
    params = {"case": "tank", "physics.pressure_form": form, "physics.gravity": 9.81, "geometry.depth": 1.0,
              "geometry.np": 50}
    base = {"pressure_l2_rel_error": 0.005, "bottom_pressure_rel_error": 0.01, "max_displacement": 1e-4,
            "max_speed": 1e-3}
    base.update(metrics)
    return params, {"case": "tank", "status": "ok", "info": {"dx": 0.02}, "metrics": base}


def test_every_case_has_criteria():
    assert set(validate.ACCEPTANCE) == set(validate.CASE_NAMES) == {"plate", "tank", "dambreak", "dambreak3d"}
    assert validate.REFERENCE_SETTINGS["plate"] == {"geometry.np": 50, "boundary.virtual": "layered"}
    assert validate.REFERENCE_SETTINGS["tank"]["geometry.np"] == 50


def test_tank_standard_limits():
    checks = {c.metric: c for c in validate.check_summary(*_tank())}
    assert set(checks) == {"pressure_l2_rel_error", "bottom_pressure_rel_error", "max_displacement", "max_speed"}
    assert all(c.passed for c in checks.values())
    assert checks["max_displacement"].limit == pytest.approx(0.5 * 0.02)  # 0.5 dx
    assert checks["max_speed"].limit == pytest.approx(1e-2 * math.sqrt(9.81))  # 1e-2 sqrt(g H)
    assert checks["pressure_l2_rel_error"].limit == 0.02
    assert checks["bottom_pressure_rel_error"].limit == 0.015
    failed = validate.check_summary(*_tank(bottom_pressure_rel_error=0.02, max_displacement=0.011))
    assert [c.metric for c in failed if not c.passed] == ["bottom_pressure_rel_error", "max_displacement"]


def test_tank_modified_displacement_limit():
    checks = {c.metric: c for c in validate.check_summary(*_tank("modified", max_displacement=2e-9))}
    assert checks["max_displacement"].limit == 1e-9
    assert not checks["max_displacement"].passed
    assert validate.check_summary(*_tank("modified", max_displacement=0.0))[2].passed


def test_plate_and_dambreak_limits():
    plate = validate.check_summary({"case": "plate"}, {"status": "ok", "metrics": {"max_abs_error_interior": 0.49}})
    assert [(c.metric, c.limit, c.passed) for c in plate] == [("max_abs_error_interior", 0.5, True)]
    db = validate.check_summary({"case": "dambreak"},
                                {"status": "ok", "metrics": {"front_rmse_vs_martin_moyce_T2.5": 0.16}})
    assert [(c.metric, c.limit, c.passed) for c in db] == [("front_rmse_vs_martin_moyce_T2.5", 0.15, False)]


def test_missing_or_nan_metric_fails():
    for value in (None, float("nan")):
        (c,) = validate.check_summary({"case": "plate"}, {"status": "diverged: x",
                                                          "metrics": {"max_abs_error_interior": value}})
        assert not c.passed
    (c,) = validate.check_summary({"case": "dambreak"}, {"status": "diverged: at step 3", "metrics": {}})
    assert not c.passed and c.value_text() == "diverged"


def test_format_table_columns():
    text = validate.format_table(validate.check_summary(*_tank(max_speed=1.0)))
    header = text.splitlines()[0].split()
    assert header == ["case", "metric", "sphlab", "reference", "tolerance", "result"]
    assert "FAIL" in text and "pass" in text and "0.5 dx = 0.01 m" in text


def test_quick_is_stated_and_shortens_the_tank():
    assert validate.case_settings("tank", quick=True)["time.t_end"] < 5.0
    assert "time.t_end" not in validate.case_settings("tank", quick=False)
    assert "tank" in validate.QUICK_NOTE and "1 s" in validate.QUICK_NOTE


def test_validate_passes_and_fails_by_the_table(tmp_path):
    """validate() on two short plate runs whose outcome the physics decides: mirrored ghost layers
    hold the steady Fourier series to a few hundredths of a degree at np = 20 (the quick study),
    the paper's single contour row leaves the support truncated at the walls and errs by degrees
    (docs/plate.md). The first passes the 0.5 °C of the table, the second fails it."""
    quiet = {"time.dt": "auto", "output.plots": False}
    checks, ok = validate.validate(["plate"], out=tmp_path / "layered", echo=lambda msg: None,
                                   overrides={"plate": {"geometry.np": 20, **quiet}})
    assert ok and [(c.metric, c.passed) for c in checks] == [("max_abs_error_interior", True)]
    summary = json.loads((tmp_path / "layered" / "plate" / "summary.json").read_text())
    assert checks[0].value == summary["metrics"]["max_abs_error_interior"] < checks[0].limit == 0.5
    assert (tmp_path / "layered" / "plate" / "report.html").is_file()

    checks, ok = validate.validate(["plate"], out=tmp_path / "contour", echo=lambda msg: None,
                                   overrides={"plate": {"geometry.np": 20, "boundary.virtual": "contour", **quiet}})
    assert not ok and [(c.metric, c.passed) for c in checks] == [("max_abs_error_interior", False)]
    summary = json.loads((tmp_path / "contour" / "plate" / "summary.json").read_text())
    assert checks[0].value == summary["metrics"]["max_abs_error_interior"] > 0.5
    assert "FAIL" in validate.format_table(checks)


def test_unknown_case_is_bad_input(capsys):
    with pytest.raises(CaseError):
        validate.validate(["nope"])
    assert main(["validate", "nope"]) == 2
    assert "no validation for case 'nope'" in capsys.readouterr().err
