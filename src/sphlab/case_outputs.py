"""The outputs of a case's run beyond its own files, the glue between the time loop and the
post-processing: as the time loop's output hooks (:class:`sphlab.io.background.OutputHooks`,
run beside the solver), a ParaView file per snapshot and the animation's frames; at the end, the
ParaView series, the case's figures, the animation and the report. The runner gives these to
every run it builds (:func:`sphlab.runner.simulation_for`); a bare
:class:`~sphlab.simulation.Simulation` writes its snapshots, checkpoints, probes and summary
only."""

from __future__ import annotations

import copy
import functools
import warnings
from pathlib import Path
from typing import Callable

from .io.background import OutputHooks, side_by_side
from .post.presentation import presentation
from .simulation import snapshot_count


class CaseOutputs(OutputHooks):
    """ParaView files, figures, animation and report of one run of ``case``
    (each as the case's ``output.vtk`` and ``output.plots`` ask)."""

    def __init__(self, case):
        self.case = case
        output = case.output
        self.snapshots = snapshot_count(output.every, case.t_end)  # the animation picks its frames among them
        self.vtk = output.vtk
        self.vtk_compression = output.vtk_compression
        self.plots = output.plots
        self.presentation = presentation(case.name, case.definition)
        self.animated = self.plots and self.presentation.animated
        self.wants_fields = self.animated
        self.in_process = self.vtk or self.plots  # the hooks' work may run in a process of its own
        self.report = True  # report.html (and the animation) made at the end by these hooks
        self.vtk_written: dict[str, tuple[float, str]] = {}
        self.recorder = None  # the FrameRecorder of the animation, once made (where the hooks run)
        self.frames_failed: BaseException | None = None

    def parts(self) -> list["CaseOutputs"]:
        """The ParaView files, and the rest (frames, figures, animation, report), where the run
        makes both: neither needs the other, so each may run in a process of its own."""
        if not (self.vtk and self.plots):
            return [self]
        vtk, rest = copy.copy(self), copy.copy(self)
        vtk.plots = vtk.animated = vtk.wants_fields = vtk.report = False
        vtk.vtk_written = {}
        rest.vtk = False
        return [vtk, rest]

    # -- beside the solver (the hooks' process, or the output thread) -------------------------
    def on_start(self) -> None:
        if not self.plots:
            return
        from .post import plotting  # noqa: F401  (loads matplotlib, with the Agg backend)
        if self.animated:
            try:
                self.recorder = self._frame_recorder()
            except Exception as exc:  # no frames: the end of the run draws the animation from the files
                self.frames_failed = exc

    def _frame_recorder(self):
        """The recorder of the animation's frames, drawn as the snapshots are written (cases with
        an animation whose colour scale is known before the run), or None. It draws the
        snapshots that the animation of the whole run shows."""
        from .post.animation import ANIMATION_FRAMES, FrameRecorder, animation_limits, frame_pick
        params = dict(self.case.params, case=self.case.name)
        field = self.presentation.field_for(None)
        limits = animation_limits(params, self.case.info, field)
        if limits is None:
            return None
        wanted = {int(k) for k in frame_pick(self.snapshots, ANIMATION_FRAMES)}
        return FrameRecorder(params, {"info": self.case.info}, field, limits, wanted=wanted)

    def on_snapshot(self, path: Path, index: int, t: float, fields: dict | None) -> None:
        if self.vtk:
            from .io.export import write_vtu
            run_dir = Path(path).parents[1]  # (the snapshot's run folder: RUN_DIR/snapshots/...)
            self.vtk_written[path.name] = write_vtu(run_dir, path, self.vtk_compression)
        recorder = self.recorder
        if fields is not None and recorder is not None and self.frames_failed is None and index in recorder.wanted:
            try:
                recorder.add(index, t, fields)
            except Exception as exc:  # a frame that cannot be drawn is drawn again from the files
                self.frames_failed = exc

    # -- at the end (the hooks' process, or the run's thread) -------------------------------
    def after_run(self, run_dir: Path, wait: Callable[[], None], writing: Callable, log: Callable[[str], None]) -> None:
        run_dir = Path(run_dir)
        if self.vtk:
            from .io.export import export_vtk
            with writing(run_dir / "export"):
                wait()
                export_vtk(run_dir, self.vtk_written, self.vtk_compression)
        if not self.report:
            return
        from .post.report import after_run, strict, write_animation  # the animation (cases that move) and report.html
        recorded = None
        wait()  # (the frames of every snapshot are drawn)
        if self.frames_failed is not None:
            if strict():  # the test suite: a failure of the live frames is a bug to see
                raise self.frames_failed
            log(f"warning: the animation's frames were not drawn during the run "
                f"({self.frames_failed.__class__.__name__}: {self.frames_failed}); drawing them from the snapshots")
        else:
            recorded = self.recorder
        # the case's figures (in their parts) and the animation side by side, each part in a process
        # of its own where the process can fork: after the solver both cores are free
        parts = ()
        if self.plots and self.presentation.figures is not None:
            parts = self.presentation.figure_parts or (self.presentation.figures,)
        jobs = [functools.partial(part, run_dir) for part in parts]
        if self.animated:
            jobs.append(functools.partial(write_animation, run_dir, recorded))
        with writing(run_dir / "plots"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            outcomes = side_by_side(jobs)
            for ok, value in outcomes[:len(parts)]:
                if not ok:
                    raise value
        animation = outcomes[len(parts)] if len(jobs) > len(parts) else None
        after_run(run_dir, figures=self.plots, log=log, recorded=recorded, animation=animation)
