"""A run place of the lab's page ("A" or "B"): the view of its run, the particles drawn here as
one picture coloured by the chosen field over the walls, its colour bar, the frame rate the
browser receives, the status line, and when the run ends its metrics against their limits and a
link to its report."""

from __future__ import annotations

import html
import time
from dataclasses import dataclass, field

import numpy as np
from bokeh.models import ColorBar, ColumnDataSource, CustomJS, Div, LinearColorMapper, Range1d
from bokeh.palettes import Inferno256, Plasma256, Viridis256
from bokeh.plotting import figure

from ..particles import FLUID, seen_from
from .runs import LabRun

STATUS_INTERVAL_S = 0.5
"""The status line (time, steps) is rewritten at most this often: a changed text makes the browser
lay the page out again, which costs more than drawing a frame."""

PALETTES = {"pressure": Viridis256, "speed": Plasma256, "density": Viridis256, "temperature": Inferno256}
VIEW_WIDTH = 560

FPS_JS = """
const now = performance.now();
const w = window.sphlab_frames = window.sphlab_frames || {};
if (cb_obj.data.image.length == 0) { return; }
const s = w[slot] = w[slot] || {count: 0, first: now, times: [], shown: 0};
s.count += 1;
s.last = now;
s.times.push(now);
while (s.times.length && now - s.times[0] > 1000) { s.times.shift(); }
s.mean = s.count > 1 ? 1000 * (s.count - 1) / (now - s.first) : 0;
if (now - s.shown > 1000) {
    s.shown = now;
    fps.text = `view ${slot}: ${s.times.length} frames/s (${s.mean.toFixed(1)} on average since the first frame)`;
}
"""
"""Counts the frames a view receives (each redraws its plot): the rate over the last second and
the mean since the view's first frame, shown beside the view once a second (and kept in
``window.sphlab_frames`` for the tests and benchmarks)."""


def colour_limits(values: np.ndarray, now: tuple[float, float] | None) -> tuple[float, float] | None:
    """The colour scale for a frame: its 1st to 99th percentile (a few extreme particles do not
    wash out the rest) with room to grow, or None to keep the scale ``now``: it changes when the
    values leave it or fill less than 60 % of the scale they would get (a steady scale, and a
    colour bar redrawn a few times in a run rather than at every frame)."""
    if values.size == 0 or not np.any(np.isfinite(values)):
        return None if now is not None else (0.0, 1.0)
    lo, hi = (float(v) for v in np.nanpercentile(values, [1.0, 99.0]))
    if not hi > lo:
        hi = lo + max(abs(lo) * 1e-3, 1e-9)
    pad = 0.15 * (hi - lo)
    low, high = lo - pad, hi + pad
    if lo >= 0.0 > low:  # a field that is never negative keeps a scale from 0
        low = 0.0
    if now is not None and now[0] <= lo and hi <= now[1] and high - low >= 0.6 * (now[1] - now[0]):
        return None
    return low, high


WALL_RGBA = 0xFFB0B0B0  # grey, opaque: an RGBA pixel's bytes read as one little-endian number


def packed_palette(palette) -> np.ndarray:
    """A palette of "#rrggbb" colours as RGBA pixels (opaque; the bytes R, G, B, A in memory)."""
    return np.array([int(c[1:3], 16) | int(c[3:5], 16) << 8 | int(c[5:7], 16) << 16 | 0xFF << 24 for c in palette],
                    dtype=np.uint32)


class ParticlePicture:
    """A run's particles drawn here as one RGBA picture of the view's pixels: a square of side dx
    at each particle, coloured by its value on the scale, over the walls (drawn once). The page
    sends the picture; the browser only puts it on the screen, which costs it less than drawing
    and colouring the squares itself (docs/lab.md, "Speed")."""

    def __init__(self, x_range: tuple[float, float], y_range: tuple[float, float], pixels: tuple[int, int],
                 dx: float, walls: np.ndarray, axes: tuple[int, int] = (0, 1)):
        self.axes = axes  # the coordinates drawn across and up (in 3D: (0, 2) from the side, (0, 1) from above)
        self.x0, self.y0 = x_range[0], y_range[0]
        self.width, self.height = pixels
        self.sx = self.width / (x_range[1] - x_range[0])
        self.sy = self.height / (y_range[1] - y_range[0])
        self.side_x, self.side_y = max(int(np.ceil(dx * self.sx)), 1), max(int(np.ceil(dx * self.sy)), 1)  # no gaps
        self.dx = dx
        self.background = np.zeros((self.height, self.width), dtype=np.uint32)  # transparent
        if walls.size:
            self.paint(self.background, walls, WALL_RGBA)

    def paint(self, picture: np.ndarray, x: np.ndarray, colour) -> None:
        """Squares of side dx centred on ``x`` (row 0 at the bottom, as Bokeh draws a picture)."""
        across, up = self.axes
        ix = np.floor((x[:, across] - 0.5 * self.dx - self.x0) * self.sx).astype(np.int64)
        iy = np.floor((x[:, up] - 0.5 * self.dx - self.y0) * self.sy).astype(np.int64)
        for oy in range(self.side_y):
            rows = np.clip(iy + oy, 0, self.height - 1)
            for ox in range(self.side_x):
                picture[rows, np.clip(ix + ox, 0, self.width - 1)] = colour

    def draw(self, x: np.ndarray, values: np.ndarray, scale: tuple[float, float], palette: np.ndarray) -> np.ndarray:
        """The picture of particles at ``x`` with ``values``: the palette over the scale, clipped at its ends."""
        picture = self.background.copy()
        low, high = scale
        k = np.nan_to_num((values - low) * (palette.size / (high - low)), nan=0.0, posinf=palette.size - 1.0,
                          neginf=0.0)
        self.paint(picture, x, palette[np.clip(k.astype(np.int64), 0, palette.size - 1)])
        return picture


def views_of(dim: int) -> list[tuple[str, tuple[int, int]]]:
    """A run's views, each a name suffix and the coordinates drawn across and up: in 2D the plane;
    in 3D from the side (x across, z up: the plane of the 2D cases) and from above (x, y)."""
    return [("", (0, 1))] if dim == 2 else [("", (0, 2)), ("-top", (0, 1))]


@dataclass
class Slot:
    """One of the page's two run places, "A" and "B": what it shows of its run, and how it draws it."""

    name: str
    holder: object  # the column the view goes in
    run: LabRun | None = None
    last_seq: int = 0
    last_status: float = 0.0  # when the status line was last written (perf_counter)
    scale: tuple[float, float] | None = None  # the colour scale shown
    curves_drawn: list | None = None  # the comparison curves drawn last (a frame keeps them until new ones come)
    shown_outcome: str = ""
    pictures: list = field(default_factory=list)  # per view: its ParticlePicture ...
    sources: list = field(default_factory=list)  # ... and the picture the browser shows
    drawn: int = 0  # particles in the picture shown
    frames_sent: int = 0  # frames sent to the browser
    mapper: LinearColorMapper | None = None  # of the colour bar
    bar: ColorBar | None = None
    shown_field: str = ""  # the field the view shows
    palette: np.ndarray = field(default_factory=lambda: packed_palette(Viridis256))
    status: Div | None = None
    results: Div | None = None
    curves: list = field(default_factory=list)  # per comparison: (the run's source, the moving reference's)

    def attach(self, run: LabRun) -> None:
        """The view of ``run`` here (in 3D two: from the side and from above): its particles (walls
        in grey, fixed), its status line, its results when it ends."""
        case = run.case
        p = case.particles
        self.run, self.last_seq, self.shown_outcome, self.scale, self.last_status = run, 0, "", None, 0.0
        self.curves_drawn, self.frames_sent = None, 0
        lower, upper = p.x.min(axis=0), p.x.max(axis=0)
        dx = float(case.info.get("dx", 0.0)) or float(np.min(upper - lower)) / 50
        pad = 2.0 * dx
        width = VIEW_WIDTH
        span = upper - lower + 2 * pad
        walls = p.kind != FLUID
        self.pictures, self.sources = [], []
        figures = []
        for suffix, (across, up) in views_of(p.dim):
            height = int(max(160, min(520, width * span[up] / span[across])))
            x_range = (lower[across] - pad, upper[across] + pad)
            y_range = (lower[up] - pad, upper[up] + pad)
            # the view is a bare plot (no axes, grid, title or tools to lay out again at each
            # frame: in the browser that layout costs more than drawing the particles) showing a
            # picture drawn here (:class:`ParticlePicture`); its colour bar is a plot of its own,
            # redrawn only when the scale changes
            fig = figure(width=width, height=height, x_range=Range1d(*x_range), y_range=Range1d(*y_range),
                         toolbar_location=None, outline_line_color=None, tools="", name=f"view-{self.name}{suffix}",
                         css_classes=[f"view-{self.name}{suffix}"], min_border=4)
            fig.axis.visible = False
            fig.grid.visible = False
            shown = seen_from(p.x, ~walls, (across, up), dx)
            picture = ParticlePicture(x_range, y_range, (width - 8, height - 8), dx, p.x[shown[walls[shown]]],
                                      (across, up))
            source = ColumnDataSource(dict(image=[picture.background]), name=f"particles-{self.name}{suffix}")
            fig.image_rgba(image="image", x=x_range[0], y=y_range[0], dw=x_range[1] - x_range[0],
                           dh=y_range[1] - y_range[0], source=source)
            self.pictures.append(picture)
            self.sources.append(source)
            figures.append(fig)
        label = run.fields[run.field][0]
        self.mapper = LinearColorMapper(palette=PALETTES.get(run.field, Viridis256), low=0.0, high=1.0)
        self.palette = packed_palette(PALETTES.get(run.field, Viridis256))
        bar = figure(width=width, height=62, toolbar_location=None, tools="", min_border=0, outline_line_color=None,
                     x_range=Range1d(0, 1), y_range=Range1d(0, 1), frame_height=1)
        bar.axis.visible = False
        bar.grid.visible = False
        self.bar = ColorBar(color_mapper=self.mapper, title=label, orientation="horizontal", height=10,
                            width=width - 120, title_standoff=4, padding=4)
        self.shown_field = run.field
        bar.add_layout(self.bar, "below")
        span_text = " x ".join(f"{s:.3g}" for s in span) + " m"
        window_key = f"{self.name}:{run.name}"
        fps = Div(text=f"view {self.name}: waiting for frames", name=f"fps-{self.name}", styles={"color": "#555"},
                  width=width, height=20)
        self.sources[0].js_on_change("data", CustomJS(args=dict(fps=fps, slot=window_key), code=FPS_JS))
        self.status = Div(text="starting ...", name=f"status-{self.name}", width=width, height=20)
        self.results = Div(text="", name=f"results-{self.name}", width=width)
        views = " (from the side, then from above)" if p.dim == 3 else ""
        title = Div(text=f"<b>run {self.name}</b>: {html.escape(run.name)} ({span_text}){views}", width=width,
                    height=20)
        self.holder.children = [title, self.status, *figures, bar, fps, self.results]

    def update(self) -> bool:
        """Draw the newest frame of the run, its status, and its results once it has ended; True
        when the results were shown just now."""
        run = self.run
        if run is None:
            return False
        outcome = run.outcome  # read first: after it is set, the final frame is there
        frame = run.latest()
        if frame is not None and frame.seq != self.last_seq:
            self.last_seq = frame.seq
            if frame.field != self.shown_field:  # "colour by" changed: its palette, its scale, its label
                self.show_field(frame.field)
            scale = colour_limits(frame.value, self.scale)
            if scale is not None:
                self.scale = scale
                self.mapper.update(low=scale[0], high=scale[1])
            for picture, source in zip(self.pictures, self.sources):
                source.data = dict(image=[picture.draw(frame.x, frame.value, self.scale, self.palette)])
            self.drawn = len(frame.value)
            self.frames_sent += 1
        if frame is not None and frame.curves is not None and frame.curves is not self.curves_drawn:
            self.curves_drawn = frame.curves
            for (run_source, ref_source), curve in zip(self.curves, frame.curves):
                run_source.data = dict(x=np.asarray(curve.x), y=np.asarray(curve.y))
                if curve.y_ref is not None:
                    ref_source.data = dict(x=np.asarray(curve.x_ref), y=np.asarray(curve.y_ref))
        now = time.perf_counter()
        if now - self.last_status < STATUS_INTERVAL_S and not outcome:
            return False
        self.last_status = now
        if frame is not None:
            speed = frame.steps / frame.wall_s if frame.wall_s > 0 else 0.0
            self.status.text = (f"<b>run {self.name}</b> ({html.escape(run.case.name)}): {run.state}, "
                                f"t = {frame.t:.4f} s of {run.case.t_end:g} s, {frame.steps} steps "
                                f"({speed:.0f} steps/s), {self.drawn} particles drawn")
        else:
            self.status.text = f"<b>run {self.name}</b>: {run.state} (loading the kernels ...)"
        if outcome and self.shown_outcome != outcome:
            self.shown_outcome = outcome
            self.results.text = results_html(run) + (
                f"<p style='color:#555'>view {self.name}: {self.frames_sent} of the run's {frame.seq if frame else 0} "
                f"frames sent to the page</p>")
            return True
        return False

    def show_field(self, name: str) -> None:
        palette = PALETTES.get(name, Viridis256)
        self.shown_field, self.palette, self.scale = name, packed_palette(palette), None
        self.mapper.palette = palette
        self.bar.title = self.run.fields[name][0]


def results_html(run: LabRun) -> str:
    """The run's end: its outcome and message, its metrics against their limits, its report."""
    colour = {"finished": "#1b7f3b", "stopped": "#8a6d00"}.get(run.outcome, "#b00020")
    parts = [f"<p style='color:{colour}'><b>{run.outcome}</b>: {html.escape(run.message)}</p>"]
    if run.checks:
        rows = "".join(
            f"<tr><td>{html.escape(c.metric)}</td><td>{html.escape(c.value_text())}</td>"
            f"<td>{html.escape(c.tolerance_text())}</td>"
            f"<td style='color:{'#1b7f3b' if c.passed else '#b00020'}'>{'pass' if c.passed else 'FAIL'}</td></tr>"
            for c in run.checks)
        parts.append("<table class='sphlab-metrics' style='border-collapse:collapse;font-size:13px'>"
                     "<tr><th align=left>metric</th><th align=left>value</th><th align=left>limit</th>"
                     f"<th></th></tr>{rows}</table>")
    elif run.outcome == "finished":
        metrics = run.summary.get("metrics", {})
        parts.append("<p>" + ", ".join(f"{html.escape(k)} = {html.escape(str(v))}" for k, v in metrics.items()) + "</p>")
    if run.outcome == "finished" and (run.run_dir / "report.html").is_file():
        parts.append(f"<p><a href='runs/{html.escape(run.name)}/report.html' target='_blank' "
                     f"class='sphlab-report'>the run's report</a> (run folder {html.escape(run.name)})</p>")
    elif run.run_dir.is_dir():
        parts.append(f"<p>run folder {html.escape(run.name)}"
                     + (" (continue it with sphlab resume)" if run.outcome == "stopped" else "") + "</p>")
    return "".join(parts)
