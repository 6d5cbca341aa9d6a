"""The page's controls, generated from a case's schema (:mod:`sphlab.config`): one input per key,
titled with the key and its unit, its documentation and accepted values as the input's help, and
beside it the place where a refused value's message goes (the same one-line message as the
command line's). Grouped in tabs by the key's first part (geometry, physics, time...)."""

from __future__ import annotations

import re
from typing import Any

from bokeh.models import Checkbox, Column, Div, Select, TabPanel, Tabs, TextInput

from ..cases.base import CaseDefinition
from ..config import CaseError, Param, parse_value

INPUT_WIDTH = 300
ERROR_STYLE = {"color": "#b00020", "font-size": "12px", "max-width": f"{INPUT_WIDTH}px", "white-space": "normal"}


def css_name(key: str) -> str:
    """A key as a CSS class name (``geometry.dx`` -> ``geometry-dx``)."""
    return re.sub(r"[^A-Za-z0-9_-]", "-", key)


def show_value(value: Any) -> str:
    """A value as the text of its input (what :func:`~sphlab.config.parse_value` reads back)."""
    return value if isinstance(value, str) else repr(value)


def section_of(key: str) -> str:
    return key.split(".")[0] if "." in key else "case"


class Controls:
    """The inputs of one case's keys; :meth:`read` returns the values or the messages by key."""

    def __init__(self, definition: CaseDefinition, values: dict[str, Any], on_change=None):
        self.definition = definition
        self.inputs: dict[str, Any] = {}
        self.errors: dict[str, Div] = {}
        sections: dict[str, list] = {}
        for key, param in definition.schema.items():
            widget = self._input(key, param, values[key])
            if on_change is not None and key == "preset":
                widget.on_change("value", lambda attr, old, new: on_change(new))
            error = Div(text="", styles=ERROR_STYLE, css_classes=["sphlab-error", f"error-{css_name(key)}"],
                        name=f"error:{key}")
            self.inputs[key], self.errors[key] = widget, error
            sections.setdefault(section_of(key), []).extend([widget, error])
        self.tabs = Tabs(tabs=[TabPanel(title=name, child=Column(*items)) for name, items in sections.items()],
                         name="controls")

    @staticmethod
    def _input(key: str, param: Param, value: Any):
        title = key + (f" ({param.unit})" if param.unit else "")
        help_text = f"{param.doc} Accepts {param.accepted()}."
        common = dict(title=title, description=help_text, width=INPUT_WIDTH, name=f"control:{key}",
                      css_classes=["sphlab-control", f"control-{css_name(key)}"])
        if param.kind == "bool":
            del common["title"], common["description"]
            return Checkbox(label=title, active=bool(value), **common)
        if param.choices:
            return Select(options=[str(c) for c in param.choices], value=str(value), **common)
        return TextInput(value=show_value(value), **common)

    def set_values(self, values: dict[str, Any]) -> None:
        for key, widget in self.inputs.items():
            if isinstance(widget, Checkbox):
                widget.active = bool(values[key])
            else:
                widget.value = show_value(values[key])
        self.clear_errors()

    def clear_errors(self) -> None:
        for div in self.errors.values():
            div.text = ""

    def read(self) -> tuple[dict[str, Any], dict[str, str]]:
        """(the values by key, the messages by key of the refused ones), each value checked
        against its parameter (:meth:`~sphlab.config.Param.check`)."""
        values, problems = {}, {}
        for key, widget in self.inputs.items():
            raw = widget.active if isinstance(widget, Checkbox) else widget.value
            if isinstance(raw, str):
                text = raw.strip()
                raw = parse_value(text) if text else text
            try:
                values[key] = self.definition.schema[key].check(key, raw)
            except CaseError as exc:
                problems[key] = str(exc)
        return values, problems

    def show_errors(self, problems: dict[str, str]) -> None:
        self.clear_errors()
        for key, message in problems.items():
            self.errors[key].text = message
        if problems:  # the first refused key's tab comes to the front
            first = section_of(next(iter(problems)))
            names = [tab.title for tab in self.tabs.tabs]
            if first in names:
                self.tabs.active = names.index(first)

    def key_named_in(self, message: str) -> str | None:
        """The key a case's one-line message names first (a check across keys), if any."""
        found = [(message.find(key), -len(key), key) for key in self.inputs if key in message]
        return min(found)[2] if found else None
