"""Case parameters: defaults, validation, dotted keys, TOML in and out.

A case is a flat table of dotted keys (``physics.kernel``, ``time.dt``...). Each built-in case
declares its parameters once, as :class:`Param` entries (default, accepted values, meaning). Values
are resolved in this order: the case's defaults, then its preset (if it has one), then a case file,
then ``--set KEY=VALUE`` overrides. Anything unknown, of the wrong type or out of range raises
:class:`CaseError` with one line that names the key and what it accepts.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w


class CaseError(ValueError):
    """Bad case input. The message is one line naming the key and the accepted values."""


_MISSING = object()


@dataclass(frozen=True)
class Param:
    """One case parameter.

    ``kind`` is "float", "int", "bool", "str" or "float_or_auto"; ``choices`` limits a string or an integer;
    ``low``/``high`` bound a number (``low_open``: strictly above ``low``).
    """

    default: Any
    doc: str
    kind: str = ""
    choices: tuple = ()
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    unit: str = ""

    def __post_init__(self):
        if not self.kind:
            d = self.default
            kind = ("bool" if isinstance(d, bool) else "int" if isinstance(d, int)
                    else "float" if isinstance(d, float) else "str")
            object.__setattr__(self, "kind", kind)

    def accepted(self) -> str:
        """Human description of the accepted values."""
        if self.choices:
            return "one of " + ", ".join(f'"{c}"' if isinstance(c, str) else str(c) for c in self.choices)
        if self.kind == "bool":
            return "true or false"
        if self.kind in ("float", "int", "float_or_auto"):
            what = {"float": "a number", "int": "an integer", "float_or_auto": 'a number or "auto"'}[self.kind]
            bounds = []
            if self.low is not None:
                bounds.append(f"{'>' if self.low_open else '>='} {self.low:g}")
            if self.high is not None:
                bounds.append(f"<= {self.high:g}")
            return what + (" " + " and ".join(bounds) if bounds else "") + (f" ({self.unit})" if self.unit else "")
        return "a string"

    def check(self, key: str, value: Any) -> Any:
        """Return ``value`` converted to this parameter's type, or raise CaseError."""
        bad = CaseError(f"{key} = {_show(value)} is not accepted; expected {self.accepted()}")
        k = self.kind
        if k == "float_or_auto" and value == "auto":
            return "auto"
        if k == "bool":
            if not isinstance(value, bool):
                raise bad
            return value
        if k in ("float", "int", "float_or_auto"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise bad
            try:  # an integer beyond the float range (10**400) overflows
                if k == "int":
                    if isinstance(value, float):
                        if not value.is_integer():
                            raise bad
                        value = int(value)
                else:
                    value = float(value)
                if not math.isfinite(value):
                    raise bad
            except OverflowError:
                raise bad from None
            if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
                raise bad
            if self.high is not None and value > self.high:
                raise bad
            if self.choices and value not in self.choices:
                raise bad
            return value
        if not isinstance(value, str):
            raise bad
        if self.choices and value not in self.choices:
            raise bad
        return value


def _show(value: Any) -> str:
    if isinstance(value, str):  # control characters (a line break) shown escaped: messages are one line
        text = '"' + "".join(c if c.isprintable() else repr(c)[1:-1] for c in value) + '"'
    else:
        text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def flatten(table: dict, prefix: str = "") -> dict[str, Any]:
    """Nested TOML tables to dotted keys."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, dotted + "."))
        else:
            out[dotted] = value
    return out


def nest(flat: dict[str, Any]) -> dict:
    """Dotted keys to nested tables (the inverse of :func:`flatten`)."""
    out: dict = {}
    for dotted, value in flat.items():
        parts = dotted.split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML literal (number, true/false, quoted string), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_set(item: str) -> tuple[str, Any]:
    """Split ``KEY=VALUE`` from the command line."""
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key or not text.strip():
        raise CaseError(f"--set {item!r} is malformed; expected KEY=VALUE, e.g. physics.kernel=quintic_spline")
    return key, parse_value(text.strip())


def read_toml(path: Path) -> dict[str, Any]:
    """Read a case file to dotted keys, with one-line errors."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CaseError(f"case file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CaseError(f"case file {path} cannot be read: {exc.__class__.__name__}") from None
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"case file {path} is not valid TOML: {str(exc).splitlines()[0]}") from None
    return flatten(table)


def resolve(schema: dict[str, Param], values: dict[str, Any], presets: dict[str, dict] | None = None) -> dict[str, Any]:
    """Defaults, then preset, then ``values``; every key checked. Returns dotted keys in schema order."""
    for key in values:
        if key not in schema:
            raise CaseError(f"unknown key {key!r}; accepted keys: {', '.join(schema)}")
    resolved = {key: param.default for key, param in schema.items()}
    if presets:
        preset = schema["preset"].check("preset", values.get("preset", resolved["preset"]))
        resolved.update(presets[preset])
    for key, value in values.items():
        resolved[key] = schema[key].check(key, value)
    return resolved


def to_toml(flat: dict[str, Any], header: str = "") -> str:
    """Dotted keys to TOML text (top-level keys first)."""
    body = tomli_w.dumps(nest(flat))
    return (header + "\n" if header else "") + body


def describe(schema: dict[str, Param]) -> str:
    """The defaults as a commented TOML file: the documentation of a case's keys."""
    # one table per section, in order of first appearance, top-level keys first (a TOML table
    # may not be declared twice, and the common keys follow each case's own)
    sections: dict[str, list[tuple[str, Param]]] = {"": []}
    for key, param in schema.items():
        head, _, name = key.rpartition(".")
        sections.setdefault(head, []).append((name, param))
    lines = []
    for head, entries in sections.items():
        if not entries:
            continue
        lines.append(f"\n[{head}]" if head else "")
        for name, param in entries:
            lines.append(f"# {param.doc} Accepts {param.accepted()}.")
            lines.append(tomli_w.dumps({name: param.default}).strip())
    return "\n".join(lines).strip() + "\n"
