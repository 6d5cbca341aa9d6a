"""Callbacks of the time loop (``sphlab.simulation.callbacks``): a user's own (the example of
docs/custom_cases.md), every kind of schedule, the bits of a run with and without callbacks, and
a callback's state through a checkpoint and a resume."""

from __future__ import annotations

import contextlib
import hashlib
import io
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

import sphlab
from sphlab.particles import FLUID
from sphlab.runner import simulation_for
from sphlab.simulation import AtEnd, EveryCall, TimeInterval, WallTimeInterval

DOCS = Path(__file__).resolve().parents[1] / "docs"
# a small dam break: a 2 cm spacing, 30 ms of flow (a few hundred steps)
SMALL = {"geometry.dx": 0.0114, "geometry.tank_length": 0.3, "time.t_end": 0.03, "output.every": 0.01,
         "output.plots": False, "output.vtk": False}


def snapshot_digest(run_dir: Path) -> dict[str, str]:
    """Every dataset of every snapshot, hashed."""
    out = {}
    for path in sorted((run_dir / "snapshots").glob("snapshot_*.h5")):
        with h5py.File(path) as f:
            for name in f:
                out[f"{path.name}/{name}"] = hashlib.sha256(np.ascontiguousarray(f[name][()]).tobytes()).hexdigest()
    return out


def water_energy(x_v_m_kind) -> float:
    v, m, kind = x_v_m_kind
    water = kind == FLUID
    return 0.5 * float(np.sum(m[water] * np.sum(v[water] ** 2, axis=1)))


def test_the_kinetic_energy_callback_of_the_docs_prints_the_energy_of_each_snapshot(tmp_path):
    """The example of docs/custom_cases.md ("Your own callback"), run as written (its run folder
    in tmp_path, a shorter run): it prints the kinetic energy at t = 0.01, 0.02, ... and each
    printed value is 1/2 sum m v^2 of the water in the snapshot at that time (the callback runs on
    the snapshots' times, after them), to the printed digits."""
    text = (DOCS / "custom_cases.md").read_text(encoding="utf-8")
    section = text.split("## Your own callback", 1)[1].split("\n## ", 1)[0]
    (code,) = re.findall(r"```python\n(.*?)```", section, re.S)
    assert '"runs/energy"' in code and "TimeInterval(0.01)" in code
    code = code.replace('"runs/energy"', repr(str(tmp_path / "energy")))
    code = code.replace('overrides={"time.t_end": 0.05, "output.every": 0.01}', f"overrides={SMALL!r}")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(code, "energy.py", "exec"), {"__name__": "__main__"})
    lines = re.findall(r"t = ([0-9.]+) s  kinetic energy (\S+) J/m", printed.getvalue())
    assert [t for t, _ in lines] == ["0.010", "0.020", "0.030"]
    snapshots = sorted((tmp_path / "energy" / "snapshots").glob("snapshot_*.h5"))[1:]  # (t = 0 is before any call)
    assert len(snapshots) == 3
    for (t, printed_energy), path in zip(lines, snapshots):
        with h5py.File(path) as f:
            assert f.attrs["t"] == pytest.approx(float(t), abs=1e-12)
            energy = water_energy((f["v"][()], f["m"][()], f["kind"][()]))
        assert energy > 0
        assert float(printed_energy) == float(f"{energy:.6g}")


@pytest.mark.parametrize("dt", ["auto", 2.5e-4], ids=["cfl-step", "fixed-step"])
def test_every_schedule_runs_when_it_says_and_none_changes_the_bits(tmp_path, dt):
    """With callbacks of every kind (one on the snapshots' times, one that does not land, one
    that stops at the first step reaching its times, one per wall-time second, one between all
    calls, one at the end) the run writes the same bits as a run with none; each ran when its
    schedule says. With the CFL step and with a fixed one (the clock counts those steps itself)."""
    small = {**SMALL, "time.dt": dt}
    plain = sphlab.run(sphlab.load_case("dambreak", overrides=small), out=tmp_path / "plain")
    seen: dict[str, list] = {"on_times": [], "passing": [], "reaching": [], "wall": [], "calls": [], "end": []}
    sim = simulation_for(sphlab.load_case("dambreak", overrides=small), tmp_path / "with", callbacks=[
        ("on_times", lambda s: seen["on_times"].append(s.t), TimeInterval(0.01)),
        ("passing", lambda s: seen["passing"].append(s.t), TimeInterval(0.004, land=False)),
        ("reaching", lambda s: seen["reaching"].append((s.t, s.scheme.dt_last, s.steps)),
         TimeInterval(0.002, land=False, reach=True)),
        ("wall", lambda s: seen["wall"].append(s.t), WallTimeInterval(1e-9)),
        ("calls", lambda s: seen["calls"].append(s.calls), EveryCall()),
        ("end", lambda s: seen["end"].append((s.t, (s.run_dir / "summary.json").is_file())), AtEnd()),
    ])
    result = sim.run()
    assert snapshot_digest(result.run_dir) == snapshot_digest(plain.run_dir)
    assert result.summary["steps"] == plain.summary["steps"]
    assert seen["on_times"] == [0.01, 0.02, 0.03]  # landed exactly
    # after the call that passes a multiple of 4 ms (a call may pass two), never twice for one
    bins = [int(t / 0.004 + 1e-9) for t in seen["passing"]]
    assert 3 <= len(bins) <= 7 and bins == sorted(set(bins)) and bins[0] >= 1
    # at every 2 ms, the first step that reaches it: the step before it was short of it (the
    # snapshots' times, 10 ms apart, are landed on, and reached there exactly)
    reaching = seen["reaching"]
    assert len(reaching) == 15 and len({steps for _, _, steps in reaching}) == 15
    for k, (t, dt_last, _) in enumerate(reaching, start=1):
        assert t >= 0.002 * k * (1 - 1e-12) and t - dt_last < 0.002 * k, (k, t, dt_last)
    assert len(seen["wall"]) == sim.calls  # due after every call at this interval
    assert seen["calls"] == list(range(sim.calls + 1))  # before the first call, then after each
    assert seen["end"] == [(sim.t, True)]


def test_a_callback_named_twice_or_without_a_schedule_is_refused(tmp_path):
    sim = simulation_for(sphlab.load_case("dambreak", overrides=SMALL), tmp_path / "run")
    with pytest.raises(ValueError, match="already registered"):
        sim.add_callback("snapshots", print, EveryCall())
    with pytest.raises(TypeError, match="not a schedule"):
        sim.add_callback("mine", print, 0.01)
    with pytest.raises(ValueError, match="positive number of seconds"):
        TimeInterval(0.0)
    with pytest.raises(ValueError, match="reach=True asks for land=False"):
        TimeInterval(0.01, reach=True)


class Counter:
    """A callback with a state: the times it ran at."""

    def __init__(self):
        self.times: list[float] = []

    def __call__(self, sim) -> None:
        self.times.append(sim.t)

    def state(self) -> dict:
        return {"times": list(self.times)}

    def restore(self, state: dict) -> None:
        self.times = [float(t) for t in state["times"]]


def test_a_callbacks_state_and_schedule_survive_a_kill_and_a_resume(tmp_path):
    """A run stopped between two calls (as by Ctrl-C: a checkpoint) and resumed with the same
    callback gives the same bits as the run in one go, and the callback's own state and its
    schedule continue where they were: it ran at the same times as in the run in one go."""
    overrides = {**SMALL, "time.t_end": 0.04}
    whole = Counter()
    one_go = simulation_for(sphlab.load_case("dambreak", overrides=overrides), tmp_path / "one_go",
                            callbacks=[("counter", whole, TimeInterval(0.005))]).run()
    first = Counter()

    def stop_after_half(sim):
        if sim.t >= 0.02:
            sim.request_stop()
    sim = simulation_for(sphlab.load_case("dambreak", overrides=overrides), tmp_path / "split",
                         callbacks=[("counter", first, TimeInterval(0.005)), ("stop", stop_after_half, EveryCall())])
    with pytest.raises(sphlab.simulation.Interrupted):
        sim.run()
    assert 0 < len(first.times) < len(whole.times)
    again = Counter()
    # a callback new at the resume, on times that stop the calls where they reach them: its times
    # before the resume are due at once, before any call (a call asked to reach a time already
    # reached would take no step), then one at each later multiple of 4 ms; it changes no bit either
    reaching = Counter()
    resumed = sphlab.resume(tmp_path / "split", callbacks=[("counter", again, TimeInterval(0.005)),
                                                           ("reaching", reaching, TimeInterval(0.004, land=False,
                                                                                                reach=True))])
    assert again.times == whole.times  # its state from the checkpoint, then the rest of the times
    assert snapshot_digest(resumed.run_dir) == snapshot_digest(one_go.run_dir)
    t_resume = reaching.times[0]
    assert t_resume >= 0.02 and [int(t / 0.004 + 1e-9) for t in reaching.times[1:]] == list(
        range(int(t_resume / 0.004 + 1e-9) + 1, 11))


def test_the_stepping_time_ends_before_the_metrics(tmp_path, monkeypatch):
    """``stepping_s`` (the solver time the benchmarks compare with peers) is the loop and the
    snapshots' writes it waits for, not the case's metrics after it: with metrics that take
    0.5 s, the run's wall time holds them and its stepping time does not (a few steps of a
    small dam break after its first call, which loads or compiles the kernels, take a few ms)."""
    import time as clock
    case = sphlab.load_case("dambreak", overrides={**SMALL, "time.t_end": 0.005})
    finish = case.definition.finish
    monkeypatch.setattr(type(case.definition), "finish", lambda self, sim: (clock.sleep(0.5), finish(sim))[1])
    summary = sphlab.run(case, out=tmp_path / "run").summary
    assert summary["wall_s"] - summary["stepping_s"] >= 0.5
    assert summary["stepping_s"] - summary["first_call_s"] < 0.5


def test_the_plate_stops_at_the_first_step_that_reaches_a_time():
    """The heat scheme's compiled loop with a time to reach (``t_reach``): it stops at the first
    step at or past it, the step before short of it, and no step is cut (the plate's steps are
    all of the fixed dt); without one it runs to its end time."""
    case = sphlab.load_case("plate", overrides={"geometry.np": 20})
    scheme, p = case.scheme, case.particles
    scheme.prepare(p)
    scheme.set_dt(None)
    dt = scheme.dt
    steps, t = scheme.advance(p, 0.0, 1.0, 10**6, t_reach=7.5 * dt)
    assert steps == 8 and t == pytest.approx(8 * dt, rel=1e-12)
    steps, t = scheme.advance(p, t, 20 * dt, 10**6)
    assert steps == 12 and t == pytest.approx(20 * dt, rel=1e-12)
