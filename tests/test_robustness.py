"""Faults a long run meets: SIGKILL, SIGINT and SIGTERM, a time step far above the stability
limit, a full disk, an unwritable output folder; and determinism (the same bits run after run,
with 1, 2 or 3 threads, and after a kill and resume).

The dam break runs coarse (dx = 6.5 mm, 324 fluid particles) and short (t_end = 0.03 s), each
run in a fresh process, so that the thread count, the kill and the signals are real. Every run is
compared with one uninterrupted two-thread run, array by array and bit by bit (``tobytes``:
``np.array_equal`` would take -0.0 for 0.0 and could not compare NaNs).
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sphlab.cli import main
from sphlab.io.checkpoint import list_checkpoints, read_checkpoint
from sphlab.io.snapshots import list_snapshots, read_snapshot
from sphlab.particles import FLUID

DAMBREAK = ["dambreak", "--set", "geometry.dx=0.0065", "--set", "time.t_end=0.03",
            "--set", "output.plots=false", "--set", "output.vtk=false", "--quiet"]
TIMING = ("wall_s", "stepping_s", "first_call_s")


# Below SERIAL_BELOW particles the loops run on one thread whatever NUMBA_NUM_THREADS says, and above
# it a run chooses its thread count by timing its calls; the processes here lift the first and fix
# the count with SPHLAB_THREADS, so that "2 threads" really runs the parallel loops on two.
_MAIN = "import sys, sphlab._jit as j; j.SERIAL_BELOW = 0; from sphlab.cli import main; sys.exit(main(sys.argv[1:]))"


def sphlab_cmd(*args) -> list[str]:
    return [sys.executable, "-c", _MAIN, *map(str, args)]


def env_with(**extra) -> dict:
    env = dict(os.environ)
    env.update({k: str(v) for k, v in extra.items()})
    return env


def run_sphlab(*args, threads: int = 2, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(sphlab_cmd(*args), env=env_with(NUMBA_NUM_THREADS=threads, SPHLAB_THREADS=threads), capture_output=True,
                          text=True, timeout=timeout)


def wait_for(predicate, proc: subprocess.Popen, timeout: float = 240.0) -> bool:
    """Poll ``predicate`` until true; False if the process ended first."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        if proc.poll() is not None:
            return predicate()
        time.sleep(0.002)
    raise AssertionError("timed out waiting for the run")


def snapshots(run_dir: Path) -> list[tuple[float, int, dict]]:
    return [read_snapshot(p) for p in list_snapshots(run_dir)]


def assert_same_run(a: Path, b: Path) -> None:
    """Bit-identical snapshots, probe files and summaries (but for the wall times)."""
    sa, sb = snapshots(a), snapshots(b)
    assert len(sa) == len(sb) and len(sa) >= 2
    for (ta, ka, da), (tb, kb, db) in zip(sa, sb):
        assert (ta, ka) == (tb, kb)
        assert list(da) == list(db)
        for name in da:
            a_arr, b_arr = np.asarray(da[name]), np.asarray(db[name])
            assert (a_arr.dtype, a_arr.shape) == (b_arr.dtype, b_arr.shape), name
            assert a_arr.tobytes() == b_arr.tobytes(), f"{name} differs at t = {ta}"
    for probe in sorted((a / "probes").glob("*.csv")):
        assert probe.read_bytes() == (b / "probes" / probe.name).read_bytes(), probe.name
    summary_a = json.loads((a / "summary.json").read_text())
    summary_b = json.loads((b / "summary.json").read_text())
    for key in TIMING:
        summary_a.pop(key), summary_b.pop(key)
    assert summary_a == summary_b


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The uninterrupted dam break, 2 threads."""
    out = tmp_path_factory.mktemp("robust") / "reference"
    done = run_sphlab("run", *DAMBREAK, "-o", out, threads=2)
    assert done.returncode == 0, done.stderr
    return out


@pytest.mark.parametrize("threads", [1, 3])
def test_same_bits_with_one_two_and_three_threads_and_run_after_run(reference, tmp_path, threads):
    out = tmp_path / f"threads-{threads}"
    done = run_sphlab("run", *DAMBREAK, "-o", out, threads=threads)
    assert done.returncode == 0, done.stderr
    assert_same_run(reference, out)
    # every process times its calls differently (the calls aim at 0.2 s of wall time), so the
    # runs below, compared with the same reference, check run after run as well


def test_sigkill_then_resume_is_bit_identical(reference, tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen(sphlab_cmd("run", *DAMBREAK, "--set", "output.checkpoint_every=0.002", "-o", out),
                            env=env_with(NUMBA_NUM_THREADS=2, SPHLAB_THREADS=2), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(lambda: len(list_checkpoints(out)) >= 1, proc), "no checkpoint before the run ended"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run ended before it was killed"
    assert not (out / "summary.json").exists()
    _, state, _ = read_checkpoint(list_checkpoints(out)[-1])
    assert 0 < state["t"] < 0.03
    done = run_sphlab("resume", out, "--quiet")
    assert done.returncode == 0, done.stderr
    assert "resuming" in done.stderr
    assert_same_run(reference, out)
    assert len(list_checkpoints(out)) <= 2  # the latest two are kept
    assert not list(out.rglob(".*.tmp*"))  # no temporary file of the killed process is left


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_with_a_resumable_checkpoint(reference, tmp_path, sig, code):
    out = tmp_path / sig.name
    proc = subprocess.Popen(sphlab_cmd("run", *DAMBREAK, "--set", "output.checkpoint_every=0.002", "-o", out),
                            env=env_with(NUMBA_NUM_THREADS=2, SPHLAB_THREADS=2), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        # signal once the stepping is under way: at the first checkpoint, t = 0.002 s of 0.03 s
        assert wait_for(lambda: len(list_checkpoints(out)) >= 1, proc), "no checkpoint before the run ended"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert "Traceback" not in err
    message = err.strip().splitlines()[-1]
    assert f"interrupted by {sig.name}" in message and "sphlab resume" in message
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    checkpoint = Path(summary["checkpoint"])
    assert checkpoint.is_file() and list_checkpoints(out)[-1] == checkpoint
    _, state, _ = read_checkpoint(checkpoint)
    assert 0.002 <= state["t"] < 0.03 and state["steps"] == summary["steps"]
    if sig == signal.SIGINT:  # resume completes, to the same bits as the uninterrupted run
        done = run_sphlab("resume", out, "--quiet")
        assert done.returncode == 0, done.stderr
        assert_same_run(reference, out)
        done = run_sphlab("resume", out, "--quiet")  # a finished run is not run again
        assert done.returncode == 0 and "status ok" in done.stdout


def error_lines(err: str) -> list[str]:
    """stderr without the warnings and the one-off compile note."""
    return [line for line in err.strip().splitlines() if not line.startswith(("warning: ", "compiling kernels"))]


def run_cli(argv, capsys):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_tenfold_time_step_diverges_with_a_diagnostic(tmp_path, capsys):
    out = tmp_path / "diverged"
    # the CFL step of the default dam break is 4e-5 s
    code, _, err = run_cli(["run", "dambreak", "--set", "time.dt=4e-4", "--set", "time.t_end=0.05",
                            "-o", out, "--quiet"], capsys)
    assert code == 1
    lines = error_lines(err)
    assert len(lines) == 1 and "Traceback" not in err, err
    message = lines[0]
    for needle in ("diverged at step", "t = ", "id ", ") m", "Likely cause", "time.dt", '"auto"',
                   "last good state"):
        assert needle in message, (needle, message)
    assert any(q in message for q in ("not finite", "left the domain", "density outside"))
    assert "exceeds the stability limit" in err  # the pre-run warning
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "diverged" and summary["message"] == message.removeprefix("sphlab: ")
    # the snapshot of the last output time stays, and the state before the failing step is kept
    assert (out / "snapshots" / "snapshot_0000.h5").is_file()
    t_good, step_good, good = read_snapshot(summary["last_good"])
    assert step_good >= 0 and np.all(np.isfinite(good["x"])) and np.all(np.isfinite(good["rho"]))
    assert f"step {step_good + 1}," in message  # the step right after the last good state


TINY_PLATE = ["plate", "--set", "geometry.np=10", "--set", "time.t_end=0.01", "--set", "time.dt=1e-5", "--set", "output.every=0.002",
              "--set", "output.plots=false", "--set", "output.vtk=false", "--set", "steady.tol=0", "--quiet"]


def test_disk_full_mid_run_keeps_what_was_written(tmp_path, capsys, monkeypatch):
    import sphlab.simulation.snapshots as simulation  # where the run writes its snapshots
    calls = []
    real = simulation.write_snapshot

    def fill_up(*args, **kwargs):
        calls.append(args[1])
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(*args, **kwargs)

    monkeypatch.setattr(simulation, "write_snapshot", fill_up)
    out = tmp_path / "full"
    code, _, err = run_cli(["run", *TINY_PLATE, "-o", out], capsys)
    assert code == 1
    lines = error_lines(err)
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "disk full" in lines[0] and "snapshot_0002.h5" in lines[0] and "kept" in lines[0]
    assert [p.name for p in list_snapshots(out)] == ["snapshot_0000.h5", "snapshot_0001.h5"]
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"
    assert not list(out.rglob(".*.tmp*"))


def test_unwritable_output_folder_is_an_error_before_work(tmp_path, capsys):
    if os.geteuid() == 0:  # permissions do not stop root
        if not Path("/sys").is_dir():
            pytest.skip("needs a folder that cannot be written")
        out = Path("/sys") / "sphlab-test-run"
    else:
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        out = locked / "run"
    code, _, err = run_cli(["run", *TINY_PLATE, "-o", out], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "not writable" in err, err  # nothing else printed
    assert not out.exists()


def test_checkpoints_leave_the_solution_alone_and_fixed_steps_resume_exactly(tmp_path, capsys, monkeypatch):
    """The plate (fixed time step): checkpoints every call and calls of one step give the bits of
    one long call, and an interrupt (at a step between events) resumes to the same bits."""
    import sphlab.simulation.clock as clock  # the call size
    plain = tmp_path / "plain"
    assert run_cli(["run", *TINY_PLATE, "-o", plain], capsys)[0] == 0
    monkeypatch.setattr(clock, "CALL_WALL_S", 1e-9)  # every call: one step
    small = tmp_path / "small"
    assert run_cli(["run", *TINY_PLATE, "--set", "output.checkpoint_every=0.0001", "-o", small], capsys)[0] == 0
    assert len(list_checkpoints(small)) == 2
    assert_same_run(plain, small)

    stopped = tmp_path / "stopped"
    undo = signal_at_step(monkeypatch, 333, signal.SIGINT)
    code, _, err = run_cli(["run", *TINY_PLATE, "--set", "output.checkpoint_every=0", "-o", stopped], capsys)
    assert code == 130 and "interrupted by SIGINT at step 333" in err
    undo()
    code, _, err = run_cli(["resume", stopped, "--quiet"], capsys)
    assert code == 0, err
    assert_same_run(plain, stopped)


def signal_at_step(monkeypatch, step: int, signum):
    """Raise ``signum`` in the run (as the signal handler would) between the first two calls at
    or after ``step``; returns the function that takes the patch back."""
    from sphlab.simulation.callbacks import Callbacks
    real = Callbacks.between_calls

    def interrupt(self, sim):
        real(self, sim)
        if sim.steps >= step and sim._signals.pending is None:
            sim._signals.pending = signum

    monkeypatch.setattr(Callbacks, "between_calls", interrupt)
    return lambda: monkeypatch.setattr(Callbacks, "between_calls", real)


def test_resume_refuses_what_it_cannot_continue(tmp_path, capsys, monkeypatch):
    code, _, err = run_cli(["resume", tmp_path], capsys)  # not a run folder
    assert code == 2 and "not a run folder" in err and len(err.strip().splitlines()) == 1
    short = tmp_path / "short"  # "auto": a run shorter than a minute writes no checkpoint
    assert run_cli(["run", *TINY_PLATE, "-o", short], capsys)[0] == 0
    assert list_checkpoints(short) == []
    (short / "summary.json").unlink()
    code, _, err = run_cli(["resume", short], capsys)
    assert code == 2 and "no checkpoint" in err

    stopped = tmp_path / "stopped"
    undo = signal_at_step(monkeypatch, 100, signal.SIGTERM)
    assert run_cli(["run", *TINY_PLATE, "-o", stopped], capsys)[0] == 143
    undo()
    toml = stopped / "case.toml"
    toml.write_text(toml.read_text().replace("T_top = 100.0", "T_top = 50.0"))
    code, _, err = run_cli(["resume", stopped], capsys)
    assert code == 2 and "differs from the case of checkpoint" in err


def test_a_3d_divergence_names_each_particle_by_its_three_coordinates():
    """The divergence message of a 3D run gives the particles' x, y and z (a 2D run's x and y):
    on the 3D tank with one fluid particle's density set far outside the band, the guard finds
    it and the message places it where it is."""
    import sphlab
    from sphlab.simulation.guard import describe_divergence, find_divergence
    case = sphlab.load_case("tank", {"geometry.dim": 3, "geometry.np": 6})
    p = case.particles
    k = int(np.flatnonzero(p.kind == FLUID)[5])
    p.rho[k] = 3000.0
    what, where = find_divergence(p, case.domain, case.scheme.density_band)
    assert what.startswith("density outside") and list(where) == [k]
    message = describe_divergence(p, what, where, 7, 0.01, "")
    x, y, z = p.x[k]
    assert f"id {p.id[k]} at ({x:.4g}, {y:.4g}, {z:.4g}) m" in message, message


@pytest.mark.parametrize("dim", [2, 3])
def test_the_guard_finds_each_kind_of_divergence_and_passes_a_sound_state(dim):
    """The guard's compiled first pass (``state_is_sound``) and the NumPy checks behind it, each
    on its own: a sound state passes both; a NaN in any particle's position, velocity, density,
    pressure or temperature (a wall particle's or a fluid particle's), a fluid particle beyond the
    domain and a fluid density outside the band fail both, and the NumPy checks name that
    particle; a wall particle beyond the domain is no divergence (walls may lie outside it)."""
    import sphlab
    from sphlab.simulation.guard import find_divergence
    from sphlab.simulation.soundness import state_is_sound
    case = sphlab.load_case("tank", {"geometry.dim": dim, "geometry.np": 6})
    p, band = case.particles, case.scheme.density_band
    lower, upper = (np.asarray(b, float) * np.ones(dim) for b in case.domain)

    def sound():
        return state_is_sound(p.x, p.v, p.rho, p.p, p.T, p.kind, lower, upper, float(band[0]), float(band[1]))

    assert sound() and find_divergence(p, case.domain, band) is None
    fluid, wall = np.flatnonzero(p.kind == FLUID), np.flatnonzero(p.kind != FLUID)
    changes = [("x", wall[1], 0, np.nan, "position is not finite"),
               ("v", wall[3], dim - 1, np.nan, "velocity is not finite"),
               ("rho", fluid[1], None, np.nan, "density is not finite"),
               ("p", wall[2], None, np.inf, "pressure is not finite"),
               ("T", fluid[3], None, np.nan, "temperature is not finite"),
               ("x", fluid[2], dim - 1, np.max(upper) + 1.0, "particles left the domain"),
               ("rho", fluid[4], None, band[0] * 0.5, "density outside")]
    for name, k, d, value, expected in changes:
        arr = getattr(p, name)
        kept = arr[k].copy()
        if d is None:
            arr[k] = value
        else:
            arr[k, d] = value
        assert not sound(), name
        what, where = find_divergence(p, case.domain, band)
        assert what.startswith(expected) and list(where) == [k], (name, what, where)
        arr[k] = kept
    p.x[wall[0], 0] = np.min(lower) - 1.0
    assert sound() and find_divergence(p, case.domain, band) is None
