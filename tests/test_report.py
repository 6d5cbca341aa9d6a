"""The run report (report.html), the field figures and the animation, on one tiny dam break run."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pytest

import sphlab
from sphlab.post import animation, plotting, report
from sphlab.io import run_folder
from sphlab.cli import main
from sphlab.config import CaseError

from conftest import headless_chromium

TINY = {"geometry.dx": 0.012, "geometry.tank_length": 0.4, "time.t_end": 0.04, "output.every": 0.01,
        "output.vtk": False}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """One tiny dam break (10 x 10 fluid particles, 0.04 s): figures, animation and report at the end."""
    out = tmp_path_factory.mktemp("report") / "db"
    sphlab.run(sphlab.load_case("dambreak", overrides=TINY), out=out)
    return out


def test_animation_frames_drawn_during_the_run_show_the_snapshots(tmp_path, monkeypatch):
    """The frames drawn beside the solver, as the snapshots were written, are pixel for pixel the
    frames drawn afterwards from the snapshot files with the same colour scale: each frame shows
    its own snapshot's state, at its own time. And the run's animation was encoded from them.
    (The hooks on the output thread, so that their frames can be read here; in their own process
    they make the same files: tests/test_io.py.)"""
    import numpy as np
    from sphlab.io import background
    from sphlab.io.snapshots import read_snapshot
    from sphlab.runner import simulation_for as simulation
    monkeypatch.setattr(background, "OUTPUT_PROCESS", False)
    sim = simulation(sphlab.load_case("dambreak", overrides=TINY), tmp_path / "db")
    sim.run()
    live = sim.outputs.recorder
    assert live is not None and live.field == "speed"
    snaps, _ = run_folder.snapshot_times(sim.run_dir)
    assert len(snaps) == 5 and sorted(live.pixels) == list(range(5))  # t = 0, 0.01, ..., 0.04
    params, summary = run_folder.load_run(sim.run_dir)
    again = animation.FrameRecorder(params, summary, live.field, live.limits)
    for k, snap in enumerate(snaps):
        t, _, fields = read_snapshot(snap)
        again.add(k, t, fields)
        assert np.array_equal(again.pixels[k], live.pixels[k]), f"frame {k}"
    assert not np.array_equal(live.pixels[0], live.pixels[4])  # the water moved
    assert run_folder.animation_path(sim.run_dir).stat().st_mtime >= snaps[-1].stat().st_mtime


def test_animation_frames_paint_each_fluid_particle_in_its_colour_where_it_is(run_dir):
    """Each frame is painted from the arrays: every fluid particle's pixel has the colour of its
    value on the scale (here half the fluid at the top of the scale, half at the bottom), at the
    particle's place in the axes; the pixels away from every particle keep the background."""
    import numpy as np
    from sphlab.io.snapshots import read_snapshot
    from sphlab.particles import FLUID
    params, summary = run_folder.load_run(run_dir)
    snaps, _ = run_folder.snapshot_times(run_dir)
    t, _, fields = read_snapshot(snaps[-1])
    fluid = np.flatnonzero(fields["kind"] == FLUID)
    top, bottom = fluid[::2], fluid[1::2]
    speed = np.zeros(len(fields["kind"]))
    speed[top] = 5.0  # beyond the scale's top: its last colour
    fields = dict(fields, speed=speed)
    recorder = animation.FrameRecorder(dict(params, case="dambreak"), summary, "speed", (0.0, 1.0))
    recorder.add(0, t, fields)
    frame, painter = recorder.pixels[0], recorder._painter
    at = painter.to_pixels.transform(fields["x"])
    rows = painter.height - 1 - np.floor(at[:, 1]).astype(int)  # the pixel at each particle's centre
    cols = np.floor(at[:, 0]).astype(int)
    assert (frame[rows[top], cols[top]] == painter.table[255]).all(axis=-1).mean() > 0.9  # (a neighbour's disc may overlap)
    assert (frame[rows[bottom], cols[bottom]] == painter.table[0]).all(axis=-1).mean() > 0.9
    recorder.add(1, t, dict(fields, speed=np.zeros_like(speed)))  # the same frame, every particle at the bottom
    differ = (recorder.pixels[1] != frame).any(axis=-1)
    x0, x1, y0, y1 = painter.clip
    assert differ.sum() >= len(top)  # each particle at the top paints one pixel or more ...
    assert differ[painter.height - y1:painter.height - y0, x0:x1].sum() == differ.sum()  # ... inside the axes


def test_a_painted_particle_is_a_disc_one_spacing_across(run_dir):
    """One fluid particle alone paints a disc 0.95 particle spacings across (the spacing in pixels
    measured here through the axes' own scale): the square of side ceil(0.95 dx) up to 3 pixels,
    the pixels within half a side of its centre beyond that. Checked at the frames' 72 dpi and at
    the 120 dpi of the figures (this coarse run's spacing is 9 and 15 pixels there)."""
    import math
    import numpy as np
    from sphlab.io.snapshots import read_snapshot
    from sphlab.particles import FLUID
    params, summary = run_folder.load_run(run_dir)
    snaps, _ = run_folder.snapshot_times(run_dir)
    t, _, fields = read_snapshot(snaps[-1])
    fluid = fields["kind"] == FLUID
    lone = fields["x"][fluid][:1]
    dx = summary["info"]["dx"]
    for dpi in (72, 120):
        painter = animation.particle_panel(dict(params, case="dambreak"), summary, fields, "speed", (0.0, 1.0),
                                           dpi=dpi, title="t")
        x0, y0 = painter.to_pixels.transform([[0.0, 0.0]])[0]
        x1, _ = painter.to_pixels.transform([[1.0, 0.0]])[0]
        side = math.ceil(0.95 * dx * abs(x1 - x0))
        frame = painter.paint(lone, np.array([1.0]), "t")
        empty = painter.paint(lone[:0], np.zeros(0), "t")
        painted = (frame != empty).any(axis=-1)
        rows, cols = np.nonzero(painted)
        assert side >= 2 and np.ptp(rows) + 1 == side and np.ptp(cols) + 1 == side, (dpi, side, np.ptp(rows), np.ptp(cols))
        assert painted.sum() == len(painter.stamp) == (side * side if side <= 3 else painted.sum())


@pytest.mark.parametrize("frame", ["dam break", "square"])
def test_a_particle_panel_keeps_its_labels_and_colour_bar_inside_and_apart(run_dir, frame):
    """The particle panels (the animation's frames and the dam break's fields figure) are laid out
    at fixed margins, not by Matplotlib's layout: every text (ticks, axis labels, title, the colour
    bar's ticks and label) lies inside the picture, the colour bar beside the axes and clear of
    their tick labels, at 72 and 120 dpi, for the dam break's wide tank and for a square frame
    (the plate, the tank). Fails with a margin too small for the labels (e.g. PANEL_LEFT = 0.3)."""
    import numpy as np
    from sphlab.io.snapshots import read_snapshot
    from sphlab.particles import FLUID, VIRTUAL
    if frame == "dam break":
        params, summary = run_folder.load_run(run_dir)
        params = dict(params, case="dambreak")
        fields = read_snapshot(run_folder.snapshot_times(run_dir)[0][-1])[2]
    else:  # a square of water inside a ring of walls, in a case of no frame of its own
        grid = np.stack(np.meshgrid(np.linspace(-0.1, 1.1, 25), np.linspace(-0.1, 1.1, 25)), -1).reshape(-1, 2)
        inside = (grid > 0.0).all(axis=1) & (grid < 1.0).all(axis=1)
        params, summary = {"case": ""}, {"info": {"dx": 0.05}}
        fields = {"x": grid, "kind": np.where(inside, FLUID, VIRTUAL), "v": np.zeros_like(grid),
                  "p": np.linspace(0.0, 9000.0, len(grid))}
    for dpi in (72, 120):
        for field in ("speed", "p"):
            painter = animation.particle_panel(params, summary, fields, field, (0.0, 12345.0), dpi=dpi,
                                               title="dambreak: pressure (Pa), t = 0.300 s")
            fig = painter.figure
            renderer = fig.canvas.get_renderer()
            ax, cax = fig.axes
            picture = fig.bbox
            texts = [t for a in (ax, cax) for t in a.get_xticklabels() + a.get_yticklabels() if t.get_text()]
            texts += [ax.xaxis.label, ax.yaxis.label, cax.yaxis.label, ax.title]
            for text in texts:
                box = text.get_window_extent(renderer)
                assert (box.x0 >= picture.x0 - 0.5 and box.x1 <= picture.x1 + 0.5 and box.y0 >= picture.y0 - 0.5
                        and box.y1 <= picture.y1 + 0.5), (frame, dpi, field, text.get_text(), box, picture)
            bar = cax.get_window_extent(renderer)
            assert ax.get_tightbbox(renderer).x1 < bar.x0 and ax.get_window_extent(renderer).x1 < bar.x0, (frame, dpi)


def test_a_panel_from_the_cache_paints_the_frames_of_one_drawn_anew(run_dir, tmp_path, monkeypatch):
    """A particle panel's background is drawn once and kept in the cache folder; a panel read back
    from there paints, pixel for pixel, the frames of one Matplotlib draws anew (at the frames' 72
    dpi and the figures' 120). Another colour scale is another background, not the kept one; a
    damaged cache file is drawn around (and written anew); the cache keeps the PANELS_KEPT used
    last. Fails when the cache keeps too little of the painter (e.g. the disc's shift or the
    title's place), and without the pruning."""
    import numpy as np
    from sphlab.io.snapshots import read_snapshot
    from sphlab.particles import FLUID
    monkeypatch.setenv("SPHLAB_CACHE_DIR", str(tmp_path / "cache"))
    params, summary = run_folder.load_run(run_dir)
    params = dict(params, case="dambreak")
    snaps, _ = run_folder.snapshot_times(run_dir)
    t, _, fields = read_snapshot(snaps[-1])
    fluid = fields["kind"] == FLUID
    kept = tmp_path / "cache" / animation.PANEL_CACHE
    for dpi in (72, 120):
        drawn = animation.particle_panel(params, summary, fields, "speed", (0.0, 0.5), dpi=dpi, title="a title")
        first = animation.cached_panel(params, summary, fields, "speed", (0.0, 0.5), dpi=dpi, title="a title")
        assert first.figure is not None  # (drawn: nothing was kept yet)
        again = animation.cached_panel(params, summary, fields, "speed", (0.0, 0.5), dpi=dpi, title="a title")
        assert again.figure is None  # read from the cache
        for name in ("clip", "shift", "stamp", "title_at", "title_colour", "height"):  # all that paint() reads
            assert getattr(again, name) == getattr(drawn, name), name
        for name in ("background", "table"):
            assert np.array_equal(getattr(again, name), getattr(drawn, name)), name
        assert np.array_equal(again.to_pixels.get_matrix(), drawn.to_pixels.get_matrix())
        assert (again.norm.vmin, again.norm.vmax) == (drawn.norm.vmin, drawn.norm.vmax)
        assert (again.font.path, again.font.size) == (drawn.font.path, drawn.font.size)
        for painter in (first, again):
            for title in ("a title", "t = 0.040 s"):
                assert np.array_equal(painter.paint(fields["x"][fluid], fields["speed"][fluid], title),
                                      drawn.paint(fields["x"][fluid], fields["speed"][fluid], title)), (dpi, title)
    assert len(list(kept.glob("*.npz"))) == 2
    other = animation.cached_panel(params, summary, fields, "speed", (0.0, 1.0), dpi=72, title="a title")
    assert other.figure is not None and other.norm.vmax == 1.0 and len(list(kept.glob("*.npz"))) == 3
    # the same places on the same scale, but values beyond it: the colour bar's arrow, another background
    faster = dict(fields, speed=fields["speed"] * 100.0)
    arrow = animation.cached_panel(params, summary, faster, "speed", (0.0, 1.0), dpi=72, title="a title")
    assert arrow.figure is not None and len(list(kept.glob("*.npz"))) == 4
    # a read marks its file used (the pruning keeps the backgrounds used last)
    for path in kept.glob("*.npz"):
        os.utime(path, (1.0, 1.0))
    animation.cached_panel(params, summary, fields, "speed", (0.0, 1.0), dpi=72, title="a title")
    assert sorted(path.stat().st_mtime > 1.0 for path in kept.glob("*.npz")) == [False, False, False, True]
    for path in kept.glob("*.npz"):
        path.write_bytes(b"not a panel")
    mended = animation.cached_panel(params, summary, fields, "speed", (0.0, 0.5), dpi=72, title="a title")
    assert mended.figure is not None
    assert animation.cached_panel(params, summary, fields, "speed", (0.0, 0.5), dpi=72, title="a title").figure is None
    # the cache keeps the backgrounds used last, PANELS_KEPT of them
    monkeypatch.setattr(animation, "PANELS_KEPT", 2)
    before = set(kept.glob("*.npz"))
    newest = [animation.cached_panel(params, summary, fields, "speed", (0.0, top), dpi=72, title="a title")
              for top in (2.0, 3.0)]
    assert all(painter.figure is not None for painter in newest)
    assert len(list(kept.glob("*.npz"))) == 2 and not (set(kept.glob("*.npz")) & before)


def test_a_panel_whose_frame_has_no_source_file_is_drawn_each_time(run_dir, tmp_path, monkeypatch):
    """A case's frame defined where no source file holds it (a notebook, ``python -c``) cannot be
    part of the cache's key: its panel is drawn each time and nothing is kept (it was an
    AttributeError)."""
    import sys
    import types
    from sphlab.io.snapshots import read_snapshot
    from sphlab.post.presentation import Presentation
    monkeypatch.setenv("SPHLAB_CACHE_DIR", str(tmp_path / "cache"))
    fileless = types.ModuleType("a_notebook")
    exec("def frame(params, dx):\n    return (-0.05, 0.45), (-0.05, 0.2)\n", fileless.__dict__)
    monkeypatch.setitem(sys.modules, "a_notebook", fileless)
    monkeypatch.setattr(animation, "presentation", lambda case, definition=None: Presentation(frame_limits=fileless.frame))
    params, summary = run_folder.load_run(run_dir)
    fields = read_snapshot(run_folder.snapshot_times(run_dir)[0][-1])[2]
    for _ in range(2):
        painter = animation.cached_panel(dict(params, case="mine"), summary, fields, "speed", (0.0, 1.0), dpi=72,
                                         title="t")
        assert painter.figure is not None
    assert not (tmp_path / "cache" / animation.PANEL_CACHE).exists()


def test_the_fields_figure_is_the_same_from_the_cache_and_on_the_physical_scales(run_dir, tmp_path, monkeypatch):
    """The dam break's fields figure: the same pixels whether its two backgrounds are drawn or
    read from the cache; its colour scales are known before the run, pressure from 0 to rho0 g H
    and speed from 0 to sqrt(2 g H) (H the column's height), so that runs compare."""
    import math
    import numpy as np
    from PIL import Image
    from sphlab.cases.dambreak import figures
    monkeypatch.setenv("SPHLAB_CACHE_DIR", str(tmp_path / "cache"))
    folder = Path(shutil.copytree(run_dir, tmp_path / "db"))
    params, summary = run_folder.load_run(folder)
    height = summary["info"]["column_height"]
    assert figures.pressure_scale(params, summary["info"]) == pytest.approx((0.0, 1000.0 * 9.81 * height), rel=1e-12)
    assert figures.speed_scale(params, summary["info"], "speed") == pytest.approx((0.0, math.sqrt(2 * 9.81 * height)))
    pictures = []
    for _ in range(2):
        (path,) = figures.fields_figure(folder)
        with Image.open(path) as image:
            pictures.append(np.asarray(image).copy())
    kept = sorted((tmp_path / "cache" / animation.PANEL_CACHE).glob("*.npz"))
    assert len(kept) == 2  # one per column, on its scale:
    scales = sorted(tuple(np.load(path)["norm"]) for path in kept)
    assert scales == pytest.approx(sorted([(0.0, 1000.0 * 9.81 * height), (0.0, math.sqrt(2 * 9.81 * height))]))
    assert np.array_equal(pictures[0], pictures[1])


@pytest.fixture()
def copy_dir(run_dir, tmp_path) -> Path:
    """A copy of the tiny run to change (the module's run stays as the run left it)."""
    return Path(shutil.copytree(run_dir, tmp_path / "db"))


def test_run_writes_report_figures_and_animation(run_dir):
    assert (run_dir / "report.html").is_file()
    assert (run_dir / "plots" / "fields.png").is_file()
    assert (run_dir / "plots" / "front_height.png").is_file()
    anim = run_folder.animation_path(run_dir)
    assert anim is not None and anim.stat().st_size > 0


def test_report_references_every_png(copy_dir):
    plotting.field_figure(copy_dir, "rho", 0.02)  # one more figure: the report must pick it up
    text = report.write_report(copy_dir).read_text(encoding="utf-8")
    pngs = sorted(p.name for p in (copy_dir / "plots").glob("*.png"))
    assert len(pngs) >= 3
    for name in pngs:
        assert f"plots/{name}" in text, name
    # self-contained: every image is a data URI, nothing is fetched from elsewhere
    sources = re.findall(r'<img[^>]*\ssrc="([^"]*)"', text)
    assert sources and all(s.startswith("data:image/") for s in sources)
    assert "front_rmse_vs_martin_moyce_T2.5" in text and "0.15" in text  # metric, tolerance
    assert "case.toml" in text and 'case = &quot;dambreak&quot;' in text  # the settings


def test_report_in_headless_chromium(run_dir, tmp_path):
    driver = headless_chromium(1280, 2000)
    try:
        driver.get((run_dir / "report.html").resolve().as_uri())
        state = driver.execute_script(
            "return Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth]);")
        assert len(state) >= 2  # the two figures (and the animation when it is a GIF)
        for alt, complete, width in state:
            assert complete and width > 0, f"image {alt} did not load"
        alts = {alt for alt, _, _ in state}
        assert {"plots/fields.png", "plots/front_height.png"} <= alts
        if run_folder.animation_path(run_dir).suffix == ".gif":
            assert "plots/animation.gif" in alts
        else:
            assert driver.execute_script("return document.querySelectorAll('video').length;") == 1
        assert "dambreak" in driver.title
        shot = tmp_path / "report.png"
        driver.save_screenshot(str(shot))
        assert shot.stat().st_size > 1000
    finally:
        driver.quit()


def test_field_figure_any_field_and_time(run_dir, tmp_path):
    out = plotting.field_figure(run_dir, "p", 0.021, out=tmp_path / "p.png")
    assert out.stat().st_size > 1000
    default = plotting.field_figure(run_dir, out=tmp_path / "default.png")  # speed at the last time
    assert default.is_file()
    with pytest.raises(CaseError, match="fields: .*rho"):
        plotting.field_figure(run_dir, "no_such_field", out=tmp_path / "x.png")


def test_animation_has_one_frame_per_snapshot(copy_dir):
    path = animation.animate(copy_dir, "p", max_frames=3, fmt="gif")
    from PIL import Image
    with Image.open(path) as im:
        assert im.n_frames == 3
    assert path.name == "animation.gif"


def test_gif_without_ffmpeg(copy_dir, monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if imageio-ffmpeg were not installed
    assert animation.animate(copy_dir, max_frames=2).suffix == ".gif"


def test_mp4_with_ffmpeg(copy_dir):
    pytest.importorskip("imageio_ffmpeg", reason="MP4 needs the optional extra: pip install sphlab[video]")
    path = animation.animate(copy_dir, max_frames=3)
    assert path.name == "animation.mp4" and path.stat().st_size > 1000
    assert not (copy_dir / "plots" / "animation.gif").exists()  # one animation per run
    assert '<video controls' in report.render(copy_dir)


def test_cli_plot_animate_report(copy_dir, capsys):
    assert main(["plot", str(copy_dir), "--field", "rho", "--time", "0.03"]) == 0
    assert (copy_dir / "plots" / "field_rho_t0.0300.png").is_file()
    assert main(["plot", str(copy_dir)]) == 0
    assert main(["animate", str(copy_dir), "--gif", "--frames", "2", "--field", "speed"]) == 0
    assert (copy_dir / "plots" / "animation.gif").is_file()
    (copy_dir / "report.html").unlink()
    assert main(["report", str(copy_dir)]) == 0
    assert (copy_dir / "report.html").is_file()
    capsys.readouterr()
    assert main(["plot", str(copy_dir), "--field", "nope"]) == 2
    assert "no field 'nope'" in capsys.readouterr().err
    assert main(["report", str(copy_dir / "plots")]) == 2


def test_a_report_that_cannot_be_written_fails_the_tests(copy_dir, monkeypatch):
    """For a user a failed report.html is one warning line after a finished run; the test suite
    (tests/conftest.py sets report.STRICT_ENV) turns it into an error, so that no test passes a
    run whose report broke."""
    (copy_dir / "case.toml").unlink()  # the report shows the case file: it cannot be rendered
    with pytest.raises(CaseError, match="case.toml"):
        report.after_run(copy_dir, figures=False, log=lambda msg: None)
    monkeypatch.setenv(report.STRICT_ENV, "0")
    lines: list[str] = []
    report.after_run(copy_dir, figures=False, log=lines.append)
    assert len(lines) == 1 and lines[0].startswith("warning: report.html was not written: CaseError")


def test_a_run_without_figures_never_imports_matplotlib(tmp_path):
    """With ``output.plots = false`` a run (report and acceptance table included) reads its run
    folder without the figure code: importing matplotlib costs about a second, more than a small
    run's solver time (parameter sweeps run many such runs). In a fresh interpreter, since this
    one has matplotlib loaded already."""
    import subprocess
    import sys
    script = ("import sys, sphlab; sphlab.run(sphlab.load_case('dambreak', overrides={**%r, 'output.plots': False}), "
              "out=sys.argv[1]); print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib')[:3])"
              % (TINY,))
    done = subprocess.run([sys.executable, "-c", script, str(tmp_path / "db")], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "db" / "report.html").is_file()
    assert done.stdout.strip().splitlines()[-1] == "[]", done.stdout
