"""The lab page's live comparisons: one plot per comparison the case defines, each with its
reference on fixed axes, and on them the curves of the runs in the page's two places (both runs
on the same axes, each in its colour, with its moving reference dashed)."""

from __future__ import annotations

import numpy as np
from bokeh.models import ColumnDataSource, Range1d
from bokeh.plotting import figure

from ..cases.base import Case
from .views import Slot

RUN_COLOURS = {"A": "#1f77b4", "B": "#d62728"}


def fixed_range(values: np.ndarray) -> Range1d:
    """An axis range from 0 (or below) to beyond the reference's values, fixed: a range that
    follows the data makes the browser lay the plot out again at every frame."""
    values = np.asarray(values, dtype=float)
    lo, hi = min(0.0, float(np.nanmin(values))), float(np.nanmax(values))
    span = (hi - lo) or 1.0
    return Range1d(lo - 0.04 * span if lo < 0 else lo, hi + 0.08 * span)


class ComparisonPlots:
    """The comparisons drawn on the page, in its row ``holder``; ``slots``: the page's run places,
    whose runs' curves are drawn on them."""

    def __init__(self, holder, slots: dict[str, Slot]):
        self.holder = holder
        self.slots = slots
        self.drawn: list = []  # (live plot, its figure) of the comparisons drawn

    def shows(self, plots: list) -> bool:
        """Whether the comparisons drawn are those of ``plots`` (titles, axes and references)."""
        drawn = [plot for plot, _ in self.drawn]
        return len(drawn) == len(plots) and all(
            (a.title, a.x_label, a.y_label) == (b.title, b.x_label, b.y_label)
            and all(np.array_equal(u, v) for u, v in zip(a.reference, b.reference)) for a, b in zip(drawn, plots))

    def build(self, case: Case, plots: list | None = None) -> None:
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
        self.drawn = figures
        self.holder.children = [fig for _, fig in figures]
        for slot in self.slots.values():
            slot.curves, slot.curves_drawn = [], None
            if slot.run is not None:
                self.attach_curves(slot)

    def attach_curves(self, slot: Slot) -> None:
        colour = RUN_COLOURS[slot.name]
        slot.curves = []
        for k, (plot, fig) in enumerate(self.drawn):
            run_source = ColumnDataSource(dict(x=[], y=[]), name=f"curve-{slot.name}-{k}")
            ref_source = ColumnDataSource(dict(x=[], y=[]), name=f"reference-{slot.name}-{k}")
            label = f"run {slot.name}"
            if plot.run_style == "points":
                fig.scatter("x", "y", source=run_source, size=3, color=colour, alpha=0.6, legend_label=label)
            else:
                fig.line("x", "y", source=run_source, color=colour, line_width=2, legend_label=label)
            fig.line("x", "y", source=ref_source, color=colour, line_dash="dashed", line_width=1)
            slot.curves.append((run_source, ref_source))
