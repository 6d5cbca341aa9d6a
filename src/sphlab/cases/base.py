"""Case: a declarative description of a run (particles, scheme, time, outputs, reference).

A built-in case is a :class:`CaseDefinition` subclass in its own folder of :mod:`sphlab.cases`: a
table of parameters with defaults (:mod:`sphlab.config`), a builder that turns resolved
parameters into a :class:`Case`, and the case's probes and metrics. Its figures and acceptance
limits lie beside it in the same folder; post-processing reads the run folder.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from .._version import __version__
from ..config import Param, resolve, to_toml
from ..particles import Particles

COMMON_SCHEMA: dict[str, Param] = {
    "time.t_end": Param(1.0, "Simulated time at which the run stops.", low=0.0, low_open=True, unit="s"),
    "time.dt": Param("auto", 'Time step; "auto" for the stable step.', kind="float_or_auto",
                     low=0.0, low_open=True, unit="s"),
    "time.integrator": Param("euler", "Time integrator.", choices=("euler", "symplectic_euler", "symplectic")),
    "physics.kernel": Param("cubic_spline", "Smoothing kernel.",
                            choices=("cubic_spline", "lucy_quartic", "new_quartic", "quintic_spline", "wendland_c2")),
    "neighbours.search": Param("grid", 'Neighbour search: "grid" (cell-linked list) or "direct" (all pairs).',
                               choices=("grid", "direct")),
    "output.every": Param(0.1, "Interval between snapshots.", low=0.0, low_open=True, unit="s of simulated time"),
    "output.checkpoint_every": Param("auto", 'Interval between restart files (sphlab resume DIR); 0 = none; '
                                     '"auto": every 10 % of time.t_end once the run has taken a minute '
                                     '(shorter runs write none).', kind="float_or_auto", low=0.0,
                                     unit="s of simulated time"),
    "output.plots": Param(True, "Draw the case's figures at the end of the run."),
    "output.vtk": Param(True, "Write a ParaView (.pvd + .vtu) time series at the end of the run."),
    "output.vtk_compression": Param("none", 'Compression of the ParaView files: "none" (the fastest to write) or '
                                    '"zlib" (a third of the size, slower to write).',
                                    choices=("none", "zlib")),
}


def common(key: str, default: Any, note: str = "") -> Param:
    """The common parameter ``key`` (:data:`COMMON_SCHEMA`) with the default ``default``: its
    documentation, kind, bounds and unit kept, ``note`` added to its documentation."""
    param = COMMON_SCHEMA[key]
    doc = f"{param.doc[:-1]} ({note})." if note and param.doc.endswith(".") else param.doc + (f" ({note})" if note else "")
    return replace(param, default=default, doc=doc)


def schema_with(common_overrides: dict[str, Param], own: dict[str, Param]) -> dict[str, Param]:
    """A case's schema: top-level keys, then its own keys, then the common ones (some redefined)."""
    schema: dict[str, Param] = {"case": None}  # placeholder keeps "case" first
    schema.update(own)
    for key, param in COMMON_SCHEMA.items():
        schema[key] = common_overrides.get(key, param)
    del schema["case"]
    return schema


@dataclass(frozen=True)
class OutputSettings:
    """What a run writes, typed (the ``output.*`` keys of a built case)."""

    every: float  # s of simulated time between snapshots
    checkpoint_every: float | str  # s of simulated time between restart files, 0 (none) or "auto"
    plots: bool  # the case's figures at the end
    vtk: bool  # a ParaView series at the end
    vtk_compression: str  # "none" or "zlib"

    @classmethod
    def of(cls, params: dict[str, Any]) -> "OutputSettings":
        """From a case's resolved parameters (a custom case's schema may leave the optional ones
        out: no checkpoints, plots or ParaView files then)."""
        return cls(float(params["output.every"]), params.get("output.checkpoint_every", 0.0),
                   bool(params.get("output.plots", False)), bool(params.get("output.vtk", False)),
                   str(params.get("output.vtk_compression", "none")))


@dataclass
class Case:
    """Everything a run needs, built from resolved parameters."""

    name: str
    params: dict[str, Any]
    particles: Particles
    scheme: Any
    domain: tuple[np.ndarray, np.ndarray]  # particles outside this box mean the run diverged
    definition: "CaseDefinition"
    info: dict[str, Any] = field(default_factory=dict)  # derived numbers (dx, h, c0...) for the summary

    @property
    def t_end(self) -> float:
        """``time.t_end`` (s)."""
        return float(self.params["time.t_end"])

    @property
    def dt(self) -> float | str:
        """``time.dt``: a time step (s) or "auto"."""
        return self.params["time.dt"]

    @property
    def output(self) -> OutputSettings:
        return OutputSettings.of(self.params)

    def to_toml(self) -> str:
        return to_toml({"case": self.name, **self.params},
                       header=f"# sphlab {__version__}: the fully resolved case; `sphlab run case.toml` repeats the run")


@dataclass(frozen=True)
class Criterion:
    """One acceptance limit of a case (its folder's ``acceptance.py``): ``metric`` of the run's
    summary must stay below ``limit``."""

    metric: str
    limit: Callable[[dict, dict], float]  # (params, summary) -> tolerance in the metric's unit
    limit_text: str  # the tolerance as a formula, e.g. "0.5 dx"
    reference: str  # what the metric compares with
    unit: str = ""
    applies: Callable[[dict], bool] = lambda params: True



@dataclass(frozen=True)
class LivePlot:
    """One live comparison of a case with its reference, drawn while it runs (``sphlab lab``):
    the axes, the reference (measured points or an exact curve, fixed for the run) and how the
    run's own curve is drawn. Numbers only: the page draws them."""

    title: str
    x_label: str
    y_label: str
    reference: tuple[np.ndarray, np.ndarray]
    reference_label: str
    reference_style: str = "points"  # "points" (measurements) or "line" (an exact solution)
    run_style: str = "line"  # the run's curve: "line" (a probe series) or "points" (particles)
    invert_y: bool = False
    legend: str = "top_left"  # where the legend hides nothing (a Bokeh legend location)


@dataclass(frozen=True)
class LiveCurve:
    """The run's curve of one :class:`LivePlot` now, and where the reference moves with time
    (the plate's transient series) the reference at this time, at ``x_ref``."""

    x: np.ndarray
    y: np.ndarray
    x_ref: np.ndarray | None = None
    y_ref: np.ndarray | None = None


def constant(value: float) -> Callable[[dict, dict], float]:
    """A limit that does not depend on the run."""
    return lambda params, summary: value


class CaseDefinition:
    """Base of the built-in cases."""

    name: str = ""
    description: str = ""
    schema: dict[str, Param] = {}
    presets: dict[str, dict[str, Any]] | None = None
    # validation (the case folder's acceptance.py): the limits of its metrics, the settings it is
    # validated at (on top of its defaults), and what `sphlab validate --quick` changes
    acceptance: list[Criterion] = []
    reference_settings: dict[str, Any] = {}
    quick_settings: dict[str, Any] = {}

    def resolve(self, values: dict[str, Any]) -> dict[str, Any]:
        params = resolve(self.schema, values, self.presets)
        self.check(params)
        return params

    def check(self, params: dict[str, Any]) -> None:
        """Checks that involve more than one key (raise CaseError)."""

    def build(self, params: dict[str, Any]) -> Case:
        raise NotImplementedError

    # hooks called by the simulation -------------------------------------------------------
    def on_start(self, sim) -> None:
        """Prepare probes (called once, before the first step). Per-run values go into
        ``sim.case_state``, never on the definition: one definition serves every run of its
        case, also several at once in one process."""

    def probe(self, sim) -> dict[str, dict[str, float]] | None:
        """What the case measures at this probe time (every ``probe_every`` seconds, at t = 0 and
        at the end): values by table and column, ``{"front": {"t": t, "x": x}}``; the run keeps
        the series (``sim.probes``) and writes each table as ``probes/<table>.csv``."""
        return None

    probe_every: float | None = None
    probes_land: bool = True
    """The loop lands on every probe time (the step before it cut to reach it); False: the probes
    read the first step that reaches each probe time (within one step after it, which their
    ``t`` column gives), and no step is cut for them."""

    def finish(self, sim) -> dict[str, Any]:
        """The case's metrics for summary.json (from the probe series, ``sim.probes``, and the
        final state)."""
        return {}

    def live_plots(self, case: Case) -> list[LivePlot]:
        """The comparisons ``sphlab lab`` draws while a run of ``case`` goes on (its folder's
        ``live.py``); none by default."""
        return []

    def live_curves(self, sim) -> list[LiveCurve]:
        """The run's curves now, one per :meth:`live_plots` entry (called between compiled calls,
        in the run's process)."""
        return []
