"""Running a case: the time loop (:class:`~sphlab.simulation.Simulation`) with the outputs of
the layer above it (:class:`~sphlab.post.outputs.CaseOutputs`: ParaView files, figures,
animation, report). What ``sphlab run`` and ``sphlab resume`` do, and :func:`sphlab.run`."""

from __future__ import annotations

from pathlib import Path

from .cases import Case, load_case
from .io.run_folder import read_summary
from .post.outputs import CaseOutputs
from .simulation import Result, Simulation, default_run_dir


def simulation_for(case: Case, out: str | Path | None = None, *, progress: bool = False, log=None) -> Simulation:
    """The simulation of ``case`` into ``out`` (default ``runs/<case>-<timestamp>``) with its outputs."""
    run_dir = Path(out) if out is not None else default_run_dir(case.name)
    return Simulation(case, run_dir, progress=progress, log=log, outputs=CaseOutputs(case, run_dir))


def run(case: Case, out: str | Path | None = None, *, progress: bool = False, log=None, on_result=None) -> Result:
    """Run a case into the folder ``out`` (default ``runs/<case>-<timestamp>``): snapshots,
    probes, summary, and the outputs its ``output.*`` keys ask for. ``on_result(result)``: called
    when the run has finished and written its summary, before those outputs."""
    sim = simulation_for(case, out, progress=progress, log=log)
    sim.on_result = on_result
    return sim.run()


def resume(run_dir: str | Path, *, progress: bool = False, log=None, on_result=None) -> Result:
    """Continue the run in ``run_dir`` from its newest checkpoint to the end; the summary is the
    one an uninterrupted run writes (its wall times add up the sessions); ``on_result``: as for
    :func:`run`.

    A run that already finished (summary status "ok") is not run again: its result is returned.
    """
    run_dir = Path(run_dir)
    summary = read_summary(run_dir)
    if summary.get("status") == "ok":
        return Result(run_dir, summary, load_case(run_dir / "case.toml"))
    sim = resumed_simulation(run_dir, progress=progress, log=log)
    sim.on_result = on_result
    return sim.run()


def resumed_simulation(run_dir: str | Path, *, progress: bool = False, log=None) -> Simulation:
    """The simulation that continues the run in ``run_dir`` from its newest checkpoint, with its outputs."""
    run_dir = Path(run_dir)
    return Simulation.from_run_dir(run_dir, progress=progress, log=log,
                                   outputs=lambda case: CaseOutputs(case, run_dir))
