"""`sphlab lab`: the runs behind the page (in this process), the page's document (without a
browser), and the page itself in headless Chromium against a real `sphlab lab` server process."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from bokeh.document import Document
from bokeh.palettes import Plasma256

import sphlab
from sphlab.cases import load_case
from sphlab.io.run_folder import read_summary
from sphlab.io.snapshots import list_snapshots, read_snapshot
from sphlab.lab.page import LabPage
from sphlab.lab.headless import Lab, Page, wait_for
from sphlab.lab.runs import LabRuns, RunLimit

from conftest import headless_chromium

SHORT = {"time.t_end": 0.02, "output.plots": False, "output.vtk": False}  # 300 steps, about 0.2 s


def final_state(run_dir: Path) -> dict:
    t, _, fields = read_snapshot(list_snapshots(run_dir)[-1])
    return {"t": t, **fields}


# the runs ---------------------------------------------------------------------------------------
def test_a_lab_run_gives_the_same_bits_as_sphlab_run(tmp_path):
    """The lab's shorter calls and its frames change nothing: the final state and the probes of a
    dam break run in the lab are those of `sphlab.run`, bit for bit (the determinism promise of
    the time loop: the steps never depend on where the calls stop)."""
    runs = LabRuns(tmp_path / "lab")
    run = runs.start(load_case("dambreak", SHORT), "pressure")
    run.join(120)
    assert run.outcome == "finished", run.message
    assert run.latest().seq >= 2 and run.latest().t == pytest.approx(0.02)  # frames, the last one final
    alone = sphlab.run(load_case("dambreak", SHORT), out=tmp_path / "alone").run_dir
    a, b = final_state(run.run_dir), final_state(alone)
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    for name in ("front.csv", "height.csv"):
        assert (run.run_dir / "probes" / name).read_text() == (alone / "probes" / name).read_text()
    assert read_summary(run.run_dir)["metrics"] == read_summary(alone)["metrics"]


def test_pause_holds_the_run_and_resume_finishes_it(tmp_path):
    runs = LabRuns(tmp_path / "lab")
    run = runs.start(load_case("dambreak", {**SHORT, "time.t_end": 0.05}), "speed")
    wait_for(lambda: run.latest() is not None and run.latest().steps > 0, 120, "the first steps")
    run.pause()
    time.sleep(0.3)  # a call under way ends, and its frame arrives
    held = run.latest().seq
    time.sleep(0.5)
    assert run.state == "paused" and run.latest().seq == held
    run.resume()
    run.join(120)
    assert run.outcome == "finished" and run.latest().seq > held and run.summary["steps"] > 0


def test_stop_writes_a_checkpoint_that_resumes_and_names_no_path(tmp_path):
    runs = LabRuns(tmp_path / "lab")
    run = runs.start(load_case("dambreak", {**SHORT, "time.t_end": 0.2}), "pressure")
    wait_for(lambda: run.latest() is not None and run.latest().steps > 0, 120, "the first steps")
    run.stop()
    run.join(60)
    assert run.outcome == "stopped"
    assert read_summary(run.run_dir)["status"] == "interrupted"
    assert str(tmp_path) not in run.message and run.name in run.message  # the page never names a path
    resumed = sphlab.resume(run.run_dir)  # an ordinary run folder
    assert resumed.summary["status"] == "ok" and resumed.summary["t_end"] == pytest.approx(0.2)


def test_at_most_max_runs_at_once(tmp_path):
    runs = LabRuns(tmp_path / "lab", max_runs=1)
    first = runs.start(load_case("dambreak", {**SHORT, "time.t_end": 0.2}), "pressure")
    try:
        with pytest.raises(RunLimit, match="the most this lab runs at once"):
            runs.start(load_case("dambreak", SHORT), "pressure")
    finally:
        runs.stop_all()
    assert first.outcome == "stopped"
    runs.start(load_case("dambreak", SHORT), "pressure").join(120)  # a slot is free again


# the page's document, without a browser ---------------------------------------------------------
def cli_error(*sets: str) -> str:
    """The one line `sphlab run dambreak --set ...` prints for bad input (exit status 2)."""
    args = [a for s in sets for a in ("--set", s)]
    proc = subprocess.run([sys.executable, "-m", "sphlab.cli", "run", "dambreak", *args], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    return proc.stderr.strip().removeprefix("sphlab: error: ")


def test_a_bad_value_is_refused_beside_its_field_with_the_command_line_message(tmp_path):
    (tmp_path / "lab").mkdir()
    page = LabPage(LabRuns(tmp_path / "lab"), Document())
    page.controls.inputs["geometry.dx"].value = "-1"
    page.start("A")
    assert page.controls.errors["geometry.dx"].text == cli_error("geometry.dx=-1")
    assert page.slots["A"].run is None and not any((tmp_path / "lab").iterdir())  # nothing started
    # a check across keys names its key too: the message goes beside it
    page.controls.inputs["geometry.dx"].value = "0.2"
    page.start("A")
    key = page.controls.key_named_in(page.message.text)
    assert key is not None and page.controls.errors[key].text == cli_error("geometry.dx=0.2")
    assert page.slots["A"].run is None


def test_controls_are_the_schema(tmp_path):
    """Every key of every case is a control, titled with its unit, its help the key's documentation."""
    page = LabPage(LabRuns(tmp_path / "lab"), Document())
    for name, definition in sphlab.cases.CASES.items():
        page.choose_case(name)
        assert list(page.controls.inputs) == list(definition.schema)
        for key, param in definition.schema.items():
            widget = page.controls.inputs[key]
            text = widget.label if hasattr(widget, "label") else f"{widget.title} {widget.description}"
            assert key in text and (param.unit in text)
    page.choose_case("dambreak")
    page.controls.inputs["preset"].value = "paper"  # a preset shows its values
    assert page.controls.inputs["time.integrator"].value == "symplectic_euler"


# the page in headless Chromium ------------------------------------------------------------------
@pytest.fixture
def page(lab):
    """The lab's page open in headless Chromium (its driver quit at the end, if the test did not)."""
    driver = headless_chromium(1500, 1100)
    try:
        yield Page(driver, lab.url)
    finally:
        try:
            driver.quit()
        except Exception:  # already quit by the test (closing the tab)
            pass


@pytest.fixture
def lab(tmp_path):
    server = Lab(tmp_path / "lab")
    yield server
    server.kill()


def test_the_dam_break_runs_live_in_the_browser(lab, page, tmp_path):
    """Pick the dam break, set time.t_end = 0.05, press Run A: frames arrive (the drawn view
    changes), the surge-front curve grows over Martin & Moyce's points, the metrics appear with
    their limits when it ends, and the run folder is an ordinary one with its summary."""
    driver = page.driver
    assert driver.title == "sphlab lab"
    page.element("sphlab-control", "select")  # the controls are drawn
    page.type("time.t_end", "0.05")
    page.click("run-a")
    # paused at once (before the run's process has made its first step): the first frame drawn is
    # then certainly not the final state, however late the page draws (a short run on a loaded
    # machine could end before the page drew its first frame, and the view would not change)
    page.click("pause")
    wait_for(lambda: page.model("status-A", "text") and "drawn" in page.model("status-A", "text"), 120,
             "the first frame")
    first_view, first_curve = page.canvas_hash("view-A"), page.model("curve-A-0", "data.x.length")
    assert "paused, t = 0.0000 s" in page.model("status-A", "text")
    page.click("resume")
    shot = tmp_path / "lab-running.png"
    driver.save_screenshot(str(shot))  # the running dam break
    wait_for(lambda: page.model("results-A", "text"), 120, "the end of the run")
    results = page.model("results-A", "text")
    assert "finished" in results and "front_rmse_vs_martin_moyce_T2.5" in results and "pass" in results
    assert page.canvas_hash("view-A") != first_view, "the drawn view did not change"
    assert page.model("curve-A-0", "data.x.length") > max(first_curve, 1), "the surge-front curve did not grow"
    assert driver.execute_script("return Object.values(window.sphlab_frames)[0].count") >= 3  # frames arrived
    fluid = load_case("dambreak", {"time.t_end": 0.05}).particles.counts()["fluid"]
    assert f"{fluid} particles drawn" in page.model("status-A", "text")  # every fluid particle
    assert shot.stat().st_size > 10_000
    assert "report.html" in results and str(lab.root) not in results  # a link, never a path
    (run_dir,) = [p for p in lab.root.iterdir() if p.is_dir()]
    summary = read_summary(run_dir)
    assert summary["status"] == "ok" and summary["t_end"] == pytest.approx(0.05)
    report = driver.execute_script("return location.origin") + "/runs/" + run_dir.name + "/report.html"
    driver.get(report)
    assert "dambreak" in driver.title
    assert lab.interrupt() in (0, 130)


def test_a_bad_value_shows_its_message_in_the_page_and_starts_nothing(lab, page):
    page.type("geometry.dx", "-1")
    page.click("run-a")
    message = wait_for(lambda: page.model("error:geometry.dx", "text"), 10, "the message beside geometry.dx")
    assert message == cli_error("geometry.dx=-1")
    time.sleep(0.5)
    assert page.model("status-A", "text") is None and not any(lab.root.iterdir())


def test_closing_the_page_stops_its_run_and_sigint_stops_the_server(lab, page):
    page.type("time.t_end", "5.0")
    page.click("run-a")
    wait_for(lambda: page.model("status-A", "text") and "drawn" in page.model("status-A", "text"), 120, "the first frame")
    runs = lab.children()
    assert runs  # the run's process
    page.driver.quit()  # the tab closes
    (run_dir,) = [p for p in lab.root.iterdir() if p.is_dir()]
    summary = wait_for(lambda: (run_dir / "summary.json").is_file() and read_summary(run_dir), 30,
                       "the run to stop after the tab closed")
    assert summary["status"] == "interrupted" and summary["t_end"] < 5.0
    assert list((run_dir / "checkpoints").glob("*.h5"))  # it can be resumed
    code = lab.interrupt()
    assert code in (0, 130)

    def running() -> list[int]:  # (multiprocessing's resource tracker ends within a second of the server)
        alive = []
        for pid in runs:
            try:
                if Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                    alive.append(pid)
            except OSError:
                pass
        return alive

    wait_for(lambda: not running(), 10, "the lab's processes to end")


@pytest.mark.parametrize("name, settings", [
    ("tank", {"time.t_end": 0.02, "output.plots": False, "output.vtk": False}),
    ("plate", {"geometry.np": 20, "time.t_end": 0.05, "output.plots": False, "output.vtk": False}),
    ("dambreak", SHORT),
])
def test_the_live_comparison_of_each_case_follows_its_reference(tmp_path, name, settings):
    """The last frame's curves against the case's reference (what the page draws over it):
    the tank's particle pressures against rho0 g (H - y) within 3 % of rho0 g H (measured 1.1 %
    at t = 0.02 s: the Tait fluid's compressibility and the particles next to the walls; the
    tank's own metric limit is 5 %); the plate's centre line against the transient Fourier series
    at the same time within 1 % of the top temperature (20 x 20 particles, 0.05 s: measured
    0.12 %; a term dropped from the SPH Laplacian, or a reference at the wrong time, is off by
    several per cent); the dam break's
    front starting at Z = x/a = 1 (the column's width, within half a particle spacing) and never
    behind it."""
    case = load_case(name, settings)
    plots = case.definition.live_plots(case)
    run = LabRuns(tmp_path / "lab").start(case, "")
    run.join(120)
    assert run.outcome == "finished", run.message
    curves = run.latest().curves
    assert len(curves) == len(plots) >= 1
    params = case.params
    if name == "tank":
        p, depth = curves[0].x, curves[0].y
        scale = params["physics.rho0"] * params["physics.gravity"] * params["geometry.depth"]
        exact = np.interp(depth, plots[0].reference[1], plots[0].reference[0])
        assert p.size == case.particles.counts()["fluid"]
        assert np.max(np.abs(p - exact)) < 0.03 * scale
    elif name == "plate":
        c = curves[0]
        assert c.y_ref is not None and np.array_equal(c.x, c.x_ref)
        assert np.max(np.abs(c.y - c.y_ref)) < 0.01 * params["boundary.T_top"]
    else:
        Z = curves[0].y
        half = 0.5 * case.info["dx"] / case.info["column_width"]
        assert abs(Z[0] - 1.0) < half and np.all(np.diff(Z) >= -half) and Z[-1] > Z[0]


def test_a_diverging_run_shows_its_message_under_its_view(tmp_path):
    """time.dt = 0.01 s, far above the dam break's stable step, diverges at once: the page shows
    the time loop's one-line message (the step, the particles, the cause) and names no path;
    its run folder keeps the snapshots written before, with "status": "diverged"."""
    (tmp_path / "lab").mkdir()
    page = LabPage(LabRuns(tmp_path / "lab"), Document())
    for key, text in (("time.dt", "0.01"), ("geometry.dx", "0.0114"), ("time.t_end", "0.02"),
                      ("output.plots", None)):
        if text is None:
            page.controls.inputs[key].active = False
        else:
            page.controls.inputs[key].value = text
    page.start("A")
    run = page.slots["A"].run
    assert run is not None, page.message.text
    run.join(120)
    page.update()
    text = page.slots["A"].results.text
    assert run.outcome == "diverged" and "run diverged at step" in text
    assert str(tmp_path) not in text
    assert read_summary(run.run_dir)["status"] == "diverged"


def test_a_port_in_use_is_one_line_and_exit_status_2(lab):
    port = lab.url.rstrip("/").rsplit(":", 1)[1]
    proc = subprocess.run([sys.executable, "-m", "sphlab.cli", "lab", "--port", port, "--no-browser", "--root",
                           str(lab.root)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert lines[-1].startswith("sphlab: error: the lab cannot listen on 127.0.0.1:" + port) and "Traceback" not in proc.stderr


def test_run_b_of_another_case_is_refused_with_a_message(tmp_path):
    """The two runs share the comparison's axes: Run B of the tank beside a dam break is refused."""
    (tmp_path / "lab").mkdir()
    page = LabPage(LabRuns(tmp_path / "lab"), Document())
    page.controls.inputs["time.t_end"].value = "0.2"
    page.start("A")
    try:
        page.choose_case("tank")
        page.start("B")
        assert page.slots["B"].run is None and "must be one too" in page.message.text
    finally:
        page.stop()
        page.slots["A"].run.join(60)


def test_colour_by_during_a_run_and_reset(tmp_path):
    """"colour by" changed while a run goes on: the next frames carry the new field, and the view's
    palette and colour-bar label follow it; Reset stops the run (with its checkpoint) and clears
    the views and the runs' curves from the comparisons."""
    (tmp_path / "lab").mkdir()
    page = LabPage(LabRuns(tmp_path / "lab"), Document())
    page.controls.inputs["time.t_end"].value = "0.3"
    page.start("A")
    slot = page.slots["A"]
    run = slot.run
    wait_for(lambda: run.latest() is not None and run.latest().steps > 0, 120, "the first steps")
    page.field_select.value = "speed"
    wait_for(lambda: run.latest().field == "speed", 30, "a frame of the speed")
    page.update()
    assert slot.bar.title == "|v| (m/s)" and slot.mapper.palette[0] == Plasma256[0]
    page.reset()
    run.join(60)
    assert run.outcome == "stopped" and read_summary(run.run_dir)["status"] == "interrupted"
    assert slot.run is None and page.slots["A"].holder.children == []
    # the comparisons are the case's again, each with its reference alone (no run's curves)
    assert len(page.comparisons.children) == 2 and all(len(fig.renderers) == 1 for fig in page.comparisons.children)


def test_the_comparisons_are_drawn_before_a_run_and_a_run_adds_its_curves(tmp_path):
    """The case's comparisons (its references) are on the page before any run, so that the browser
    lays them out before the solver starts; Run A adds its curves to those very plots, and Run A
    again draws them afresh (its earlier curves gone, none drawn twice). The tank's pressure
    comparison has depth growing downwards (its axis flipped)."""
    (tmp_path / "lab").mkdir()
    page = LabPage(LabRuns(tmp_path / "lab"), Document())
    before = list(page.comparisons.children)
    assert len(before) == 2 and all(len(fig.renderers) == 1 for fig in before)  # the references alone
    page.controls.inputs["time.t_end"].value = repr(SHORT["time.t_end"])
    for key in ("output.plots", "output.vtk"):
        page.controls.inputs[key].active = False
    page.start("A")
    assert page.comparisons.children == before  # the same plots ...
    assert all(len(fig.renderers) == 3 for fig in before)  # ... with the run's curve and its moving reference
    page.slots["A"].run.join(120)
    page.start("A")
    again = page.comparisons.children
    assert again != before and all(len(fig.renderers) == 3 for fig in again)
    page.slots["A"].run.join(120)
    page.reset()
    page.choose_case("tank")
    (pressure,) = page.comparisons.children
    assert pressure.y_range.start > pressure.y_range.end  # depth down


def test_a_lab_run_leaves_a_core_to_the_page(monkeypatch):
    """On a machine of two cores a lab run steps on one thread (the browser and the server need
    the other); with more, the run chooses its own thread count."""
    import os

    from sphlab.lab import runs
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    assert runs.run_threads() == "1"
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(8)))
    assert runs.run_threads() is None


def test_a_3d_run_is_drawn_from_the_side_and_from_above(tmp_path):
    """The 3D dam break's slot shows two pictures of the same frame: from the side (x across, z
    up) the column stands at the far wall, 0.55 m high, with air above it; from above (x, y) it
    covers the tank's width at the far end, and the tank before the box is dry. The walls drawn are
    those within the water's depth: the floor in the side view, not the near side wall (which would
    cover it), and the side walls from above, not the floor. Each check is at a pixel a particle
    spacing or more from an edge, so that a square's rounding to the pixel grid cannot decide it."""
    from bokeh.models import Column

    from sphlab.lab.views import WALL_RGBA, Slot

    case = load_case("dambreak3d", {"geometry.dx": 0.05, "time.t_end": 0.002, "output.plots": False,
                                     "output.vtk": False})
    run = LabRuns(tmp_path / "lab").start(case, "speed")
    slot = Slot("A", Column())
    slot.attach(run)
    run.join(300)
    assert run.outcome == "finished", run.message
    slot.update()
    side, top = slot.pictures
    assert (side.axes, top.axes) == ((0, 2), (0, 1))
    names = [s.name for s in slot.sources]
    assert names == ["particles-A", "particles-A-top"]

    def pixel(picture, source, across, up):
        image = source.data["image"][0]
        return int(image[int((up - picture.y0) * picture.sy), int((across - picture.x0) * picture.sx)])

    side_src, top_src = slot.sources
    water = pixel(side, side_src, 2.6, 0.3)
    assert water not in (0, WALL_RGBA)  # the column, coloured by speed
    assert pixel(side, side_src, 2.6, 0.8) == 0  # air above it
    assert pixel(side, side_src, 1.5, -0.06) == WALL_RGBA  # the floor, under the dry part of the tank
    assert pixel(side, side_src, 1.5, 0.3) == 0  # no side wall over the dry part
    assert pixel(top, top_src, 2.6, 0.5) not in (0, WALL_RGBA)  # the column from above
    assert pixel(top, top_src, 1.5, 0.5) == 0  # dry: no floor drawn under it
    assert pixel(top, top_src, 1.5, -0.06) == WALL_RGBA  # a side wall
    assert pixel(top, top_src, 0.74, 0.5) == WALL_RGBA  # the box
