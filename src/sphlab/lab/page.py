"""The lab's page, one Bokeh document per browser tab: the case and its controls, the buttons,
the particles of up to two runs side by side coloured by a chosen field, the case's live
comparisons with their reference (both runs on the same axes), and when a run ends its metrics
against their limits and a link to its report.

The page polls its runs (:data:`POLL_MS`) and draws the newest frame of each; a run hands frames
from its own process (:mod:`.runs`). Closing the tab ends the session, which stops its runs (each
with its checkpoint)."""

from __future__ import annotations

import html
import time
from dataclasses import dataclass, field

import numpy as np
from bokeh.core.validation import silence
from bokeh.core.validation.warnings import EMPTY_LAYOUT, MISSING_RENDERERS
from bokeh.document import Document
from bokeh.layouts import column, row
from bokeh.models import (Button, ColorBar, ColumnDataSource, CustomJS, Div, LinearColorMapper, Range1d,
                          Select)
from bokeh.palettes import Inferno256, Plasma256, Viridis256
from bokeh.plotting import figure

from ..cases import CASES, load_case
from ..cases.base import Case
from ..config import CaseError
from ..particles import FLUID
from .controls import Controls
from .runs import LabRun, LabRuns, RunLimit, fields_of

silence(EMPTY_LAYOUT, True)  # the run places and the comparisons are empty until a run starts
silence(MISSING_RENDERERS, True)  # the colour bar's plot holds the bar only

POLL_MS = 20
"""How often the page looks for new frames (ms)."""

STATUS_INTERVAL_S = 0.5
"""The status line (time, steps) is rewritten at most this often: a changed text makes the browser
lay the page out again, which costs more than drawing a frame."""

PALETTES = {"pressure": Viridis256, "speed": Plasma256, "density": Viridis256, "temperature": Inferno256}
RUN_COLOURS = {"A": "#1f77b4", "B": "#d62728"}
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
    sends the picture; the browser only puts it on the screen. Measured in headless Chromium on
    this project's 2-core machine: 7.7 ms of the browser's time a frame for a 560 x 160 picture,
    against 16.5 ms for 1,225 squares it draws and colours itself (and 40 ms in the full page,
    where every square's colour went through the browser's colour mapping)."""

    def __init__(self, x_range: tuple[float, float], y_range: tuple[float, float], pixels: tuple[int, int],
                 dx: float, walls: np.ndarray):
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
        ix = np.floor((x[:, 0] - 0.5 * self.dx - self.x0) * self.sx).astype(np.int64)
        iy = np.floor((x[:, 1] - 0.5 * self.dx - self.y0) * self.sy).astype(np.int64)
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


def fixed_range(values: np.ndarray) -> Range1d:
    """An axis range from 0 (or below) to beyond the reference's values, fixed: a range that
    follows the data makes the browser lay the plot out again at every frame."""
    values = np.asarray(values, dtype=float)
    lo, hi = min(0.0, float(np.nanmin(values))), float(np.nanmax(values))
    span = (hi - lo) or 1.0
    return Range1d(lo - 0.04 * span if lo < 0 else lo, hi + 0.08 * span)


@dataclass
class Slot:
    """One of the page's two run places, "A" and "B"."""

    name: str
    holder: object  # the column the view goes in
    run: LabRun | None = None
    last_seq: int = 0
    last_status: float = 0.0  # when the status line was last written (perf_counter)
    scale: tuple[float, float] | None = None  # the colour scale shown
    curves_drawn: list | None = None  # the comparison curves drawn last (a frame keeps them until new ones come)
    shown_outcome: str = ""
    particles: ColumnDataSource = field(default_factory=lambda: ColumnDataSource(dict(image=[])))
    picture: ParticlePicture | None = None
    drawn: int = 0  # particles in the picture shown
    frames_sent: int = 0  # frames sent to the browser
    mapper: LinearColorMapper | None = None  # of the colour bar
    bar: ColorBar | None = None
    shown_field: str = ""  # the field the view shows
    palette: np.ndarray = field(default_factory=lambda: packed_palette(Viridis256))
    status: Div | None = None
    results: Div | None = None
    curves: list = field(default_factory=list)  # per comparison: (the run's source, the moving reference's)


class LabPage:
    """The document of one tab."""

    def __init__(self, runs: LabRuns, doc: Document, case_name: str = "dambreak"):
        self.runs = runs
        self.doc = doc
        self.case_name = case_name
        self.message = Div(text="", name="message", styles={"color": "#b00020", "max-width": "900px"})
        self.case_select = Select(title="case", options=list(CASES), value=case_name, width=300, name="case")
        self.case_select.on_change("value", lambda attr, old, new: self.choose_case(new))
        self.field_select = Select(title="colour by", options=[], width=300, name="colour")
        self.field_select.on_change("value", lambda attr, old, new: self.choose_field(new))
        buttons = []
        for label, action, kind in (("Run A", lambda: self.start("A"), "success"),
                                    ("Run B", lambda: self.start("B"), "success"),
                                    ("Pause", self.pause, "default"), ("Resume", self.resume, "default"),
                                    ("Stop", self.stop, "warning"), ("Reset", self.reset, "danger")):
            button = Button(label=label, button_type=kind, width=70, name=f"button:{label.lower().replace(' ', '-')}",
                            css_classes=[f"button-{label.lower().replace(' ', '-')}"])
            button.on_click(action)
            buttons.append(button)
        self.controls_holder = column()
        self.slots = {name: Slot(name, column(width=VIEW_WIDTH + 40)) for name in ("A", "B")}
        self.comparison_plots: list = []  # (live plot, its figure) of the comparisons drawn
        self.comparisons = row()
        intro = Div(text="<h2 style='margin:4px 0'>sphlab lab</h2>Pick a case, change its values, press "
                         "<b>Run A</b>; change a value and press <b>Run B</b> to run the second one beside it. "
                         "Each run is an ordinary run folder under the lab's root.", width=900)
        side = column(self.case_select, self.field_select, self.controls_holder, width=340)
        main = column(row(*buttons), self.message, row(self.slots["A"].holder, self.slots["B"].holder),
                      self.comparisons)
        doc.add_root(column(intro, row(side, main)))
        doc.title = "sphlab lab"
        self.controls: Controls | None = None
        self.choose_case(case_name)
        doc.add_periodic_callback(self.update, POLL_MS)
        doc.on_session_destroyed(lambda context: self.stop())

    # the controls ---------------------------------------------------------------------------------
    def choose_case(self, name: str, preset: str | None = None) -> None:
        """Show the controls of case ``name`` at its defaults (with ``preset``, where it has presets)."""
        definition = CASES[name]
        self.case_name = name
        values = definition.resolve({"preset": preset} if preset else {})
        self.controls = Controls(definition, values, on_change=self.choose_preset)
        self.controls_holder.children = [self.controls.tabs]
        case = load_case(name)
        fields = list(fields_of(case))
        self.field_select.options = fields
        self.field_select.value = fields[0]
        self.message.text = ""
        if all(slot.run is None for slot in self.slots.values()):
            # the comparisons drawn before any run: a run then adds its curves to them, and the
            # browser lays them out now rather than while the run steps (Chromium spent about a
            # second of a core building the view and the comparisons as a dam break began)
            self.build_comparisons(case)

    def choose_preset(self, preset: str) -> None:
        """A preset sets many keys: show its values (edits made before are replaced)."""
        self.choose_case(self.case_name, preset)

    def choose_field(self, name: str) -> None:
        for slot in self.slots.values():
            if slot.run is not None and slot.run.alive:
                slot.run.set_field(name)

    def read_case(self) -> Case | None:
        """The case the controls describe, or None with the messages shown beside the fields."""
        values, problems = self.controls.read()
        if problems:
            self.controls.show_errors(problems)
            self.message.text = "not started: " + html.escape(next(iter(problems.values())))
            return None
        try:
            case = load_case(self.case_name, values)
        except CaseError as exc:
            self.show_case_error(str(exc))
            return None
        self.controls.clear_errors()
        return case

    def show_case_error(self, message: str) -> None:
        key = self.controls.key_named_in(message)
        if key is not None:
            self.controls.show_errors({key: message})
        self.message.text = "not started: " + html.escape(message)

    # the buttons ----------------------------------------------------------------------------------
    def start(self, name: str) -> None:
        slot = self.slots[name]
        if slot.run is not None and slot.run.alive:
            self.message.text = f"run {name} is still going on; stop it first (or use the other run)"
            return
        case = self.read_case()
        if case is None:
            return
        other = self.slots["B" if name == "A" else "A"]
        if other.run is not None and other.run.case.name != case.name:
            self.message.text = (f"run {other.name} is a {html.escape(other.run.case.name)} run: the two runs share "
                                 f"the comparison's axes, so run {name} must be one too (Reset clears both)")
            return
        try:
            run = self.runs.start(case, self.field_select.value)
        except RunLimit as exc:
            self.message.text = html.escape(str(exc))
            return
        self.message.text = ""
        plots = case.definition.live_plots(case)
        if slot.curves or not self.comparisons_show(plots):  # a run again in this place, or other references
            slot.run = None
            self.build_comparisons(case, plots)  # fresh plots: the other run's curves drawn again on them
        self.attach(slot, run)  # (and this run's)

    def pause(self) -> None:
        for slot in self.slots.values():
            if slot.run is not None:
                slot.run.pause()

    def resume(self) -> None:
        for slot in self.slots.values():
            if slot.run is not None:
                slot.run.resume()

    def stop(self) -> None:
        """Stop the page's runs (each writes its checkpoint: its folder can be resumed)."""
        for slot in self.slots.values():
            if slot.run is not None and slot.run.alive:
                slot.run.stop()

    def reset(self) -> None:
        """Stop the runs, clear the views and the comparisons, the controls back to the defaults."""
        self.stop()
        for slot in self.slots.values():
            slot.run = None
            slot.holder.children = []
            slot.curves = []
        self.comparisons.children = []
        self.choose_case(self.case_name)

    # the views ------------------------------------------------------------------------------------
    def attach(self, slot: Slot, run: LabRun) -> None:
        """The view of ``run`` in ``slot``: its particles (walls in grey, fixed), its status line,
        its results when it ends."""
        case = run.case
        p = case.particles
        slot.run, slot.last_seq, slot.shown_outcome, slot.scale, slot.last_status = run, 0, "", None, 0.0
        slot.curves_drawn, slot.frames_sent = None, 0
        lower, upper = p.x.min(axis=0), p.x.max(axis=0)
        dx = float(case.info.get("dx", 0.0)) or float(np.min(upper - lower)) / 50
        pad = 2.0 * dx
        width = VIEW_WIDTH
        span = upper - lower + 2 * pad
        height = int(max(160, min(520, width * span[1] / span[0])))
        # the view is a bare plot (no axes, grid, title or tools to lay out again at each frame:
        # in the browser that layout costs more than drawing the particles) showing a picture
        # drawn here (:class:`ParticlePicture`); its colour bar is a plot of its own, redrawn
        # only when the scale changes
        fig = figure(width=width, height=height, x_range=Range1d(lower[0] - pad, upper[0] + pad),
                     y_range=Range1d(lower[1] - pad, upper[1] + pad), toolbar_location=None, outline_line_color=None,
                     tools="", name=f"view-{slot.name}", css_classes=[f"view-{slot.name}"], min_border=4)
        fig.axis.visible = False
        fig.grid.visible = False
        label = run.fields[run.field][0]
        slot.mapper = LinearColorMapper(palette=PALETTES.get(run.field, Viridis256), low=0.0, high=1.0)
        slot.palette = packed_palette(PALETTES.get(run.field, Viridis256))
        x_range, y_range = (lower[0] - pad, upper[0] + pad), (lower[1] - pad, upper[1] + pad)
        slot.picture = ParticlePicture(x_range, y_range, (width - 8, height - 8), dx, p.x[p.kind != FLUID])
        slot.particles = ColumnDataSource(dict(image=[slot.picture.background]), name=f"particles-{slot.name}")
        fig.image_rgba(image="image", x=x_range[0], y=y_range[0], dw=x_range[1] - x_range[0],
                       dh=y_range[1] - y_range[0], source=slot.particles)
        bar = figure(width=width, height=62, toolbar_location=None, tools="", min_border=0, outline_line_color=None,
                     x_range=Range1d(0, 1), y_range=Range1d(0, 1), frame_height=1)
        bar.axis.visible = False
        bar.grid.visible = False
        slot.bar = ColorBar(color_mapper=slot.mapper, title=label, orientation="horizontal", height=10,
                            width=width - 120, title_standoff=4, padding=4)
        slot.shown_field = run.field
        bar.add_layout(slot.bar, "below")
        span_text = f"{span[0]:.3g} m x {span[1]:.3g} m"
        window_key = f"{slot.name}:{run.name}"
        fps = Div(text=f"view {slot.name}: waiting for frames", name=f"fps-{slot.name}", styles={"color": "#555"},
                  width=width, height=20)
        slot.particles.js_on_change("data", CustomJS(args=dict(fps=fps, slot=window_key), code=FPS_JS))
        slot.status = Div(text="starting ...", name=f"status-{slot.name}", width=width, height=20)
        slot.results = Div(text="", name=f"results-{slot.name}", width=width)
        title = Div(text=f"<b>run {slot.name}</b>: {html.escape(run.name)} ({span_text})", width=width, height=20)
        slot.holder.children = [title, slot.status, fig, bar, fps, slot.results]
        self.attach_curves(slot)

    def comparisons_show(self, plots: list) -> bool:
        """Whether the comparisons drawn are those of ``plots`` (titles, axes and references)."""
        drawn = [plot for plot, _ in self.comparison_plots]
        return len(drawn) == len(plots) and all(
            (a.title, a.x_label, a.y_label) == (b.title, b.x_label, b.y_label)
            and all(np.array_equal(u, v) for u, v in zip(a.reference, b.reference)) for a, b in zip(drawn, plots))

    def build_comparisons(self, case: Case, plots: list | None = None) -> None:
        """The case's live comparisons (``plots``, by default
        :meth:`~sphlab.cases.base.CaseDefinition.live_plots`), each with its reference; the runs'
        curves are added by :meth:`attach_curves`."""
        figures = []
        for k, plot in enumerate(case.definition.live_plots(case) if plots is None else plots):
            x_ref, y_ref = plot.reference
            fig = figure(width=440, height=330, title=plot.title, x_axis_label=plot.x_label,
                         y_axis_label=plot.y_label, tools="pan,wheel_zoom,reset", name=f"comparison-{k}",
                         x_range=fixed_range(x_ref), y_range=fixed_range(y_ref))
            fig.toolbar.logo = None
            if plot.reference_style == "points":
                fig.scatter(x_ref, y_ref, size=7, fill_color=None, line_color="black", legend_label=plot.reference_label)
            else:
                fig.line(x_ref, y_ref, color="black", line_width=1.5, legend_label=plot.reference_label)
            if plot.invert_y:  # (a fixed range is flipped by its ends: it has no "flipped")
                fig.y_range.start, fig.y_range.end = fig.y_range.end, fig.y_range.start
            fig.legend.location = plot.legend
            fig.legend.label_text_font_size = "10px"
            figures.append((plot, fig))
        self.comparison_plots = figures
        self.comparisons.children = [fig for _, fig in figures]
        for slot in self.slots.values():
            slot.curves, slot.curves_drawn = [], None
            if slot.run is not None:
                self.attach_curves(slot)

    def attach_curves(self, slot: Slot) -> None:
        colour = RUN_COLOURS[slot.name]
        slot.curves = []
        for k, (plot, fig) in enumerate(self.comparison_plots):
            run_source = ColumnDataSource(dict(x=[], y=[]), name=f"curve-{slot.name}-{k}")
            ref_source = ColumnDataSource(dict(x=[], y=[]), name=f"reference-{slot.name}-{k}")
            label = f"run {slot.name}"
            if plot.run_style == "points":
                fig.scatter("x", "y", source=run_source, size=3, color=colour, alpha=0.6, legend_label=label)
            else:
                fig.line("x", "y", source=run_source, color=colour, line_width=2, legend_label=label)
            fig.line("x", "y", source=ref_source, color=colour, line_dash="dashed", line_width=1)
            slot.curves.append((run_source, ref_source))

    def update(self) -> None:
        """Draw the newest frame of each run, its status, and its results once it has ended."""
        for slot in self.slots.values():
            run = slot.run
            if run is None:
                continue
            outcome = run.outcome  # read first: after it is set, the final frame is there
            frame = run.latest()
            if frame is not None and frame.seq != slot.last_seq:
                slot.last_seq = frame.seq
                if frame.field != slot.shown_field:  # "colour by" changed: its palette, its scale, its label
                    self.show_field(slot, frame.field)
                scale = colour_limits(frame.value, slot.scale)
                if scale is not None:
                    slot.scale = scale
                    slot.mapper.update(low=scale[0], high=scale[1])
                slot.particles.data = dict(image=[slot.picture.draw(frame.x, frame.value, slot.scale, slot.palette)])
                slot.drawn = len(frame.value)
                slot.frames_sent += 1
            if frame is not None and frame.curves is not None and frame.curves is not slot.curves_drawn:
                slot.curves_drawn = frame.curves
                for (run_source, ref_source), curve in zip(slot.curves, frame.curves):
                    run_source.data = dict(x=np.asarray(curve.x), y=np.asarray(curve.y))
                    if curve.y_ref is not None:
                        ref_source.data = dict(x=np.asarray(curve.x_ref), y=np.asarray(curve.y_ref))
            now = time.perf_counter()
            if now - slot.last_status < STATUS_INTERVAL_S and not outcome:
                continue
            slot.last_status = now
            if frame is not None:
                speed = frame.steps / frame.wall_s if frame.wall_s > 0 else 0.0
                slot.status.text = (f"<b>run {slot.name}</b> ({html.escape(run.case.name)}): {run.state}, "
                                    f"t = {frame.t:.4f} s of {run.case.t_end:g} s, {frame.steps} steps "
                                    f"({speed:.0f} steps/s), {slot.drawn} particles drawn")
            else:
                slot.status.text = f"<b>run {slot.name}</b>: {run.state} (loading the kernels ...)"
            if outcome and slot.shown_outcome != outcome:
                slot.shown_outcome = outcome
                slot.results.text = self.results_html(run) + (
                    f"<p style='color:#555'>view {slot.name}: {slot.frames_sent} of the run's {frame.seq if frame else 0} "
                    f"frames sent to the page</p>")
                if run.bad_input:  # refused at set-up (e.g. a time step beyond the stable one)
                    self.show_case_error(run.message)

    @staticmethod
    def show_field(slot: Slot, name: str) -> None:
        palette = PALETTES.get(name, Viridis256)
        slot.shown_field, slot.palette, slot.scale = name, packed_palette(palette), None
        slot.mapper.palette = palette
        slot.bar.title = slot.run.fields[name][0]

    @staticmethod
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
