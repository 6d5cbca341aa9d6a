"""The lab's page, one Bokeh document per browser tab: the case and its controls, the buttons,
the particles of up to two runs side by side coloured by a chosen field, the case's live
comparisons with their reference (both runs on the same axes), and when a run ends its metrics
against their limits and a link to its report.

The page polls its runs (:data:`POLL_MS`) and draws the newest frame of each; a run hands frames
from its own process (:mod:`.runs`). Closing the tab ends the session, which stops its runs (each
with its checkpoint). Each run place and its view is a :class:`~.views.Slot`; the comparisons
are :class:`~.comparisons.ComparisonPlots`."""

from __future__ import annotations

import html

from bokeh.core.validation import silence
from bokeh.core.validation.warnings import EMPTY_LAYOUT, MISSING_RENDERERS
from bokeh.document import Document
from bokeh.layouts import column, row
from bokeh.models import Button, Div, Select

from ..cases import CASES, load_case
from ..cases.base import Case
from ..config import CaseError
from .comparisons import ComparisonPlots
from .controls import Controls
from .runs import LabRuns, RunLimit, fields_of
from .views import VIEW_WIDTH, Slot

silence(EMPTY_LAYOUT, True)  # the run places and the comparisons are empty until a run starts
silence(MISSING_RENDERERS, True)  # the colour bar's plot holds the bar only

POLL_MS = 20
"""How often the page looks for new frames (ms)."""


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
        self.comparisons = row()
        self.comparison_plots = ComparisonPlots(self.comparisons, self.slots)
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
            # browser lays them out now rather than while the run steps, when its layout work
            # would take the run's core (docs/lab.md, "Speed")
            self.comparison_plots.build(case)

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
        if slot.curves or not self.comparison_plots.shows(plots):  # a run again in this place, or other references
            slot.run = None
            self.comparison_plots.build(case, plots)  # fresh plots: the other run's curves drawn again on them
        slot.attach(run)
        self.comparison_plots.attach_curves(slot)  # (and this run's)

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
    def update(self) -> None:
        """Draw the newest frame of each run, its status, and its results once it has ended."""
        for slot in self.slots.values():
            if slot.update() and slot.run.bad_input:  # refused at set-up (e.g. a time step beyond the stable one)
                self.show_case_error(slot.run.message)
