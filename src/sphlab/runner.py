"""Running a case: the time loop (:class:`~sphlab.simulation.Simulation`) with the outputs of
the layer above it (:class:`~sphlab.case_outputs.CaseOutputs`: ParaView files, figures,
animation, report) and the callbacks asked for. :func:`simulation_for` builds every run: the
command line's (``sphlab run``, ``sphlab resume``, :func:`sphlab.run`), the lab's and the
sweeps'."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Iterable

from .case_outputs import CaseOutputs
from .cases import Case, load_case
from .io.run_folder import read_summary
from .simulation import AtEnd, Result, Simulation


def simulation_for(case: Case | None, out: str | Path | None = None, *, resume: bool = False, progress: bool = False,
                   log=None, on_result: Callable[[Result], None] | None = None,
                   callbacks: Iterable[tuple] = (), call_wall_s: float | None = None) -> Simulation:
    """The run of ``case`` into the folder ``out`` (default ``runs/<case>-<timestamp>``), with the
    case's outputs (:class:`~sphlab.case_outputs.CaseOutputs`); with ``resume``, the run that
    continues the folder ``out`` from its newest checkpoint (``case`` None: the folder's).

    ``on_result(result)``: called when the run has finished and written its summary, before
    the outputs beyond its files. ``callbacks``: ``(name, func, schedule)`` triples added after
    the run's own (:meth:`~sphlab.simulation.Simulation.add_callback`). ``call_wall_s``: the wall
    time a compiled call aims at (:class:`~sphlab.simulation.clock.StepClock`)."""
    if resume:
        sim = Simulation.from_run_dir(out, progress=progress, log=log, outputs=CaseOutputs, call_wall_s=call_wall_s)
    else:
        sim = Simulation(case, out, progress=progress, log=log, outputs=CaseOutputs(case), call_wall_s=call_wall_s)
    for name, func, schedule in callbacks:
        sim.add_callback(name, func, schedule)
    if on_result is not None:
        sim.add_callback("on_result", lambda s: on_result(s.result()), AtEnd())
    return sim


def run(case: Case, out: str | Path | None = None, *, progress: bool = False, log=None, on_result=None,
        callbacks: Iterable[tuple] = ()) -> Result:
    """Run a case into the folder ``out`` (default ``runs/<case>-<timestamp>``): snapshots,
    probes, summary, and the outputs its ``output.*`` keys ask for. ``on_result(result)``: called
    when the run has finished and written its summary, before those outputs; ``callbacks``:
    ``(name, func, schedule)`` triples (see :func:`simulation_for`)."""
    return simulation_for(case, out, progress=progress, log=log, on_result=on_result, callbacks=callbacks).run()


def resume(run_dir: str | Path, *, progress: bool = False, log=None, on_result=None,
           callbacks: Iterable[tuple] = ()) -> Result:
    """Continue the run in ``run_dir`` from its newest checkpoint to the end; the summary is the
    one an uninterrupted run writes (its wall times add up the sessions); ``on_result`` and
    ``callbacks``: as for :func:`run`.

    A run that already finished (summary status "ok") is not run again: its result is returned.
    """
    run_dir = Path(run_dir)
    summary = read_summary(run_dir)
    if summary.get("status") == "ok":
        return Result(run_dir, summary, load_case(run_dir / "case.toml"))
    return simulation_for(None, run_dir, resume=True, progress=progress, log=log, on_result=on_result,
                          callbacks=callbacks).run()


def resumed_simulation(run_dir: str | Path, *, progress: bool = False, log=None) -> Simulation:
    """The simulation that continues the run in ``run_dir`` from its newest checkpoint, with its
    outputs (:func:`simulation_for` with ``resume``)."""
    return simulation_for(None, run_dir, resume=True, progress=progress, log=log)
