"""Round trips of the io package: snapshots, CSV and VTK export, atomic writes."""

from __future__ import annotations

import json
import math
import sys
import threading
from pathlib import Path

import h5py
import meshio
import numpy as np
import pytest

import sphlab
from sphlab.io import (
    TEMP_GLOB,
    atomic_path,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    export_csv,
    export_vtk,
    json_safe,
    kind_codes,
    list_snapshots,
    read_csv_snapshot,
    read_particles,
    read_pvd,
    read_snapshot,
    write_snapshot,
)
from sphlab.particles import KIND_NAMES, Particles

SPECIAL = np.array([0.1, 1 / 3, 1e-300, -0.0, 12345.678901234567, 5e-324, -1.7976931348623157e308,
                    2.0 ** 52 + 1, 1e16, 0.0])


def make_particles(rng, n=23, dim=2) -> Particles:
    x = rng.normal(size=(n, dim))
    x[: min(n, len(SPECIAL)), 0] = SPECIAL[:n]
    p = Particles.create(
        x, rng.integers(0, 3, n), v=rng.normal(size=(n, dim)),
        rho=1000 + rng.normal(size=n), p=rng.normal(size=n) * 1e5, m=rng.random(n),
        T=rng.random(n) * 100, e=rng.random(n) * 1e-7,
    )
    p.rho[: len(SPECIAL)] = SPECIAL[: min(n, len(SPECIAL))]
    p.id = rng.permutation(n).astype(np.int64) * 3 + 7  # shuffled ids: CSV must sort them
    p.free_surface = rng.integers(0, 2, n).astype(np.int8)
    return p


@pytest.fixture
def run(tmp_path):
    rng = np.random.default_rng(1234)
    snaps = []
    for i, t in enumerate([0.0, 0.1, 1 / 3]):
        p = make_particles(rng)
        speed = np.linalg.norm(p.v, axis=1)
        extra = {"speed": speed, "accel": rng.normal(size=(p.n, 2))}
        write_snapshot(tmp_path, i, t, 10 * i, p, extra=extra)
        snaps.append((t, 10 * i, p, extra))
    return tmp_path, snaps


def same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def no_temporaries(folder) -> bool:
    return not any(folder.rglob(TEMP_GLOB))


def test_snapshot_round_trip(run):
    run_dir, snaps = run
    paths = list_snapshots(run_dir)
    assert [p.name for p in paths] == ["snapshot_0000.h5", "snapshot_0001.h5", "snapshot_0002.h5"]
    assert no_temporaries(run_dir)
    for path, (t, step, p, extra) in zip(paths, snaps):
        with h5py.File(path, "r") as f:
            assert f.attrs["t"] == t and int(f.attrs["step"]) == step
            assert f.attrs["sphlab_version"] == sphlab.__version__
            for name, arr in p.arrays().items():
                assert same_bits(f[name][()], arr), name
            assert same_bits(f["speed"][()], extra["speed"])
        t2, step2, data = read_snapshot(path)
        assert (t2, step2) == (t, step)
        assert list(data)[-2:] == ["speed", "accel"]
        t3, q = read_particles(path)
        assert t3 == t
        for name, arr in p.arrays().items():
            assert same_bits(getattr(q, name), arr), name


def test_snapshot_rejects_bad_extra(tmp_path):
    p = make_particles(np.random.default_rng(0), n=4)
    with pytest.raises(ValueError):
        write_snapshot(tmp_path, 0, 0.0, 0, p, extra={"rho": np.zeros(4)})
    with pytest.raises(ValueError):
        write_snapshot(tmp_path, 0, 0.0, 0, p, extra={"speed": np.zeros(3)})
    assert list_snapshots(tmp_path) == []


def test_list_snapshots_sorts_by_number(tmp_path):
    p = make_particles(np.random.default_rng(0), n=3)
    for i in (10000, 2, 11):
        write_snapshot(tmp_path, i, float(i), i, p)
    (tmp_path / "snapshots" / "notes.txt").write_text("x")
    assert [int(s.stem.split("_")[1]) for s in list_snapshots(tmp_path)] == [2, 11, 10000]


def test_export_csv(run):
    run_dir, snaps = run
    paths = export_csv(run_dir)
    assert [p.name for p in paths] == [f"snapshot_{i:04d}.csv" for i in range(3)]
    assert all(p.parent == run_dir / "export" for p in paths)
    assert no_temporaries(run_dir)
    for path, (t, _, p, extra) in zip(paths, snaps):
        lines = path.read_text().splitlines()
        assert lines[0] == f"# t = {t!r}"
        assert lines[1] == "x,y,kind,vx,vy,rho,p,m,T,e,free_surface,id,speed,accel_0,accel_1"
        assert len(lines) == 2 + p.n
        order = np.argsort(p.id)
        assert lines[2].split(",")[2] == KIND_NAMES[p.kind[order[0]]]
        t2, cols = read_csv_snapshot(path)
        assert t2 == t
        assert set(cols["kind"]) <= set(KIND_NAMES)
        assert same_bits(kind_codes(cols["kind"]), p.kind[order])
        assert same_bits(cols["x"], p.x[order, 0]) and same_bits(cols["y"], p.x[order, 1])
        assert same_bits(cols["vx"], p.v[order, 0]) and same_bits(cols["vy"], p.v[order, 1])
        for name in ("rho", "p", "m", "T", "e"):
            assert same_bits(cols[name], getattr(p, name)[order]), name
        assert same_bits(cols["id"], p.id[order])
        assert np.array_equal(cols["free_surface"], p.free_surface[order])
        assert cols["free_surface"].dtype.kind == "i"
        assert same_bits(cols["speed"], extra["speed"][order])
        assert same_bits(cols["accel_1"], extra["accel"][order, 1])


def test_csv_float_bits_round_trip(tmp_path):
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**63, 400, dtype=np.int64) * rng.choice([1, -1], 400)
    values = bits.view(np.float64)
    values = np.concatenate([SPECIAL, values[np.isfinite(values)], [np.inf, -np.inf, np.nan]])
    n = len(values)
    p = Particles.create(np.column_stack([values, values[::-1]]), 0, rho=values, e=values[::-1])
    write_snapshot(tmp_path, 0, 1e-300, 0, p)
    (path,) = export_csv(tmp_path)
    t, cols = read_csv_snapshot(path)
    assert t == 1e-300
    finite = np.isfinite(values)
    assert same_bits(cols["x"][finite], values[finite])
    assert same_bits(cols["rho"][finite], values[finite])
    assert np.isnan(cols["rho"][-1]) and cols["rho"][-3] == np.inf and len(cols["rho"]) == n
    assert same_bits(cols["e"][finite[::-1]], p.e[finite[::-1]])
    assert math.copysign(1.0, cols["rho"][3]) == -1.0  # -0.0 keeps its sign


def test_export_csv_3d_and_stale_files(tmp_path):
    p = make_particles(np.random.default_rng(3), n=5, dim=3)
    write_snapshot(tmp_path, 0, 0.5, 1, p)
    stale = tmp_path / "export" / "snapshot_0009.csv"
    stale.parent.mkdir(parents=True)
    stale.write_text("old")
    (path,) = export_csv(tmp_path)
    assert not stale.exists()
    assert path.read_text().splitlines()[1] == "x,y,z,kind,vx,vy,vz,rho,p,m,T,e,free_surface,id"


def test_export_vtk(run):
    run_dir, snaps = run
    pvd = export_vtk(run_dir)
    assert pvd == run_dir / "export" / "snapshots.pvd"
    assert no_temporaries(run_dir)
    root_tag = pvd.read_text()
    assert 'type="Collection"' in root_tag
    entries = read_pvd(pvd)
    assert [t for t, _ in entries] == [t for t, *_ in snaps]
    for (t, file), (_, _, p, extra) in zip(entries, snaps):
        assert file.exists() and file.parent == run_dir / "export" / "vtk"
        mesh = meshio.read(file)
        assert np.array_equal(mesh.points[:, :2], p.x) and np.all(mesh.points[:, 2] == 0)
        assert mesh.cells[0].type == "vertex" and len(mesh.cells[0].data) == p.n
        pd = mesh.point_data
        assert set(pd) == {"velocity", "rho", "p", "m", "T", "e", "kind", "id", "free_surface",
                           "speed", "accel"}
        assert pd["velocity"].shape == (p.n, 3)
        assert np.array_equal(pd["velocity"][:, :2], p.v) and np.all(pd["velocity"][:, 2] == 0)
        for name in ("rho", "p", "m", "T", "e", "kind", "id", "free_surface"):
            assert np.array_equal(pd[name], getattr(p, name)), name
        assert pd["kind"].dtype.kind == "i"
        assert np.array_equal(pd["speed"], extra["speed"])
        assert np.array_equal(pd["accel"][:, :2], extra["accel"])


def test_export_vtk_compression_follows_the_run(run):
    """The run's output.vtk_compression (its case.toml) chooses meshio's compression: zlib files
    say so in their header and are smaller (the floats of this fixture are random: the integer
    arrays and the cells are what shrinks), and both read back to the same arrays."""
    run_dir, snaps = run
    export_vtk(run_dir)  # no case.toml: uncompressed
    plain = sorted((run_dir / "export" / "vtk").glob("*.vtu"))
    plain_meshes = [meshio.read(f) for f in plain]
    plain_sizes = [f.stat().st_size for f in plain]
    assert all("compressor" not in f.read_text()[:400] for f in plain)
    (run_dir / "case.toml").write_text('case = "plate"\n[output]\nvtk_compression = "zlib"\n')
    export_vtk(run_dir)
    packed = sorted((run_dir / "export" / "vtk").glob("*.vtu"))
    assert [f.name for f in packed] == [f.name for f in plain]
    for f, size, mesh in zip(packed, plain_sizes, plain_meshes):
        assert 'compressor="vtkZLibDataCompressor"' in f.read_text()[:400]
        assert f.stat().st_size < size
        again = meshio.read(f)
        assert np.array_equal(again.points, mesh.points)
        assert set(again.point_data) == set(mesh.point_data)
        for name in mesh.point_data:
            assert np.array_equal(again.point_data[name], mesh.point_data[name]), name
    with pytest.raises(ValueError, match="output.vtk_compression"):
        export_vtk(run_dir, compression="lz4")
    from sphlab.cases.base import COMMON_SCHEMA
    from sphlab.io.export import VTK_COMPRESSIONS
    assert COMMON_SCHEMA["output.vtk_compression"].choices == tuple(VTK_COMPRESSIONS)  # a case accepts what is written


def test_a_run_writes_its_paraview_files_as_its_case_asks(tmp_path, capsys):
    """The run's hooks pass output.vtk_compression on: a tiny plate run with "zlib" writes zlib
    files (the default writes none: the test above); `sphlab export` of a run whose case.toml
    holds a value it does not accept is a one-line error naming the key, exit status 2."""
    from sphlab.cli import main
    out = tmp_path / "plate"
    sphlab.run(sphlab.load_case("plate", overrides={"geometry.np": 8, "time.t_end": 0.002, "output.every": 0.001,
                                                    "output.plots": False, "output.vtk_compression": "zlib"}),
               out=out, progress=False)
    files = sorted((out / "export" / "vtk").glob("*.vtu"))
    assert len(files) == 3
    assert all('compressor="vtkZLibDataCompressor"' in f.read_text()[:400] for f in files)
    case = (out / "case.toml").read_text()
    (out / "case.toml").write_text(case.replace('vtk_compression = "zlib"', 'vtk_compression = ["zlib"]'))
    capsys.readouterr()
    assert main(["export", str(out), "--format", "vtk"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "output.vtk_compression" in err and '"none", "zlib"' in err


def test_atomic_success_leaves_no_temporary(tmp_path):
    target = tmp_path / "sub" / "summary.json"
    atomic_write_json(target, {"a": np.float64(np.nan), "b": np.arange(3), "c": [np.inf, 1.5],
                               "d": np.int64(4), "e": (np.bool_(True), None)})
    assert json.loads(target.read_text()) == {"a": None, "b": [0, 1, 2], "c": [None, 1.5],
                                              "d": 4, "e": [True, None]}
    assert target.read_text().startswith('{\n  "a"')
    atomic_write_text(tmp_path / "a.txt", "hé\n")
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "a.txt").read_text(encoding="utf-8") == "hé\n"
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    with atomic_path(tmp_path / "c.h5") as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".c.h5.")
        assert tmp.name.endswith(".tmp.h5")
        with h5py.File(tmp, "w") as f:
            f["a"] = np.arange(2)
    with h5py.File(tmp_path / "c.h5", "r") as f:
        assert list(f["a"][()]) == [0, 1]
    assert no_temporaries(tmp_path)
    assert json_safe({np.int64(1): np.float32(2.5)}) == {1: 2.5}


def test_atomic_failure_keeps_old_file(tmp_path):
    target = tmp_path / "state.txt"
    atomic_write_text(target, "old contents\n")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            with open(tmp, "w") as fh:
                fh.write("new, half writ")
                fh.flush()
                raise RuntimeError("killed midway")
    assert target.read_text() == "old contents\n"
    assert no_temporaries(tmp_path)
    with pytest.raises(TypeError):
        atomic_write_json(target, {"bad": object()})
    assert target.read_text() == "old contents\n"
    assert no_temporaries(tmp_path)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a thread's own nice value is Linux's")
def test_output_thread_yields_to_the_solver(tmp_path):
    """The output thread runs at a lower priority than the run's thread (nice +15 on Linux), so
    that snapshot, VTK and frame work waits for a free core instead of stalling the solver."""
    import os
    import threading

    from sphlab.io.background import NICENESS, BackgroundOutputs
    main = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    outputs = BackgroundOutputs(tmp_path)
    try:
        worker = outputs._pool.submit(lambda: os.getpriority(os.PRIO_PROCESS, threading.get_native_id())).result()
    finally:
        outputs.close()
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == main  # the run's thread is untouched
    # raised to NICENESS; a process already nicer than that keeps its own (lowering needs privileges)
    assert worker == NICENESS or (main > NICENESS and worker == main)


def test_output_jobs_wait_for_the_first_compiled_call(tmp_path, monkeypatch):
    """Output jobs queued before :meth:`BackgroundOutputs.start` (the t = 0 snapshot, the plotting
    import) wait for it: the run's first compiled call loads the kernels meanwhile, undisturbed.
    Waiting for the jobs (or closing) starts them, so nothing queued is ever lost; and a run calls
    start once its first compiled call has returned."""
    import threading

    from sphlab.io.background import BackgroundOutputs
    outputs = BackgroundOutputs(tmp_path)
    written = threading.Event()

    def write():
        written.set()
        return tmp_path / "snapshot.h5"

    try:
        outputs.snapshot(write, tmp_path / "snapshot.h5")
        assert not written.wait(0.3)  # queued, not run
        outputs.start()
        assert written.wait(10.0)
        outputs.snapshot(lambda: tmp_path / "later.h5", tmp_path / "later.h5")
        outputs.close_snapshots()
    finally:
        outputs.close()
    waiting = BackgroundOutputs(tmp_path)
    done = threading.Event()
    waiting.snapshot(lambda: done.set() or tmp_path / "x.h5", tmp_path / "x.h5")
    waiting.close()  # never started by hand: closing runs the queued job
    assert done.is_set()

    from sphlab.simulation import Simulation
    starts = []
    original = BackgroundOutputs.start
    monkeypatch.setattr(BackgroundOutputs, "start", lambda self: (starts.append(sim.t), original(self))[1])
    # 1000 steps; the first compiled call takes 16
    sim = Simulation(sphlab.load_case("plate", overrides={"geometry.np": 8, "time.t_end": 0.01, "time.dt": 1e-5,
                                                          "output.plots": False}), tmp_path / "run")
    sim.run()
    assert 0.0 < starts[0] < 0.01, starts  # after the first compiled call, long before the end


TINY_DAMBREAK = {"geometry.dx": 0.012, "geometry.tank_length": 0.4, "time.t_end": 0.04, "output.every": 0.01,
                 "output.vtk": True, "output.plots": True}


def _children() -> list[int]:
    """The processes whose parent is this one (Linux's /proc)."""
    import os
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # ended meanwhile
            continue
        if int(fields[1]) == os.getpid():
            found.append(int(stat.parent.name))
    return found


def _output_files(run_dir) -> dict:
    """The bytes of the run's ParaView files and figures, by path in the run folder."""
    return {str(p.relative_to(run_dir)): p.read_bytes() for sub in ("export", "plots")
            for p in sorted((run_dir / sub).rglob("*")) if p.is_file()}


def test_the_hooks_run_in_a_process_of_their_own_and_make_the_same_files(tmp_path, monkeypatch):
    """A run's ParaView files, and its frames, figures and animation, are made in two child
    processes (at nice +15), not on a thread of the run's own (they would take Python's lock in
    turn with the solver's calls): the hooks' calls happen in other processes, which are gone when
    the run returns, and the files are the same bytes as the ones made on the output thread."""
    import os

    from sphlab.io import background
    from sphlab.case_outputs import CaseOutputs
    seen = tmp_path / "seen.txt"
    real = CaseOutputs.on_snapshot

    def on_snapshot(self, *args):  # (copied into the child by the fork, as the hooks are)
        with open(seen, "a") as fh:
            fh.write(f"{os.getpid()} {os.getpriority(os.PRIO_PROCESS, 0)}\n")
        real(self, *args)

    monkeypatch.setattr(CaseOutputs, "on_snapshot", on_snapshot)
    case = sphlab.load_case("dambreak", overrides=TINY_DAMBREAK)
    sphlab.run(case, out=tmp_path / "process")
    assert _children() == []
    calls = [line.split() for line in seen.read_text().splitlines()]
    assert len(calls) == 2 * 5  # t = 0, 0.01, ..., 0.04, in each part's process
    pids = {int(pid) for pid, _ in calls}
    assert os.getpid() not in pids and len(pids) == 2  # the ParaView files, the rest
    main = os.getpriority(os.PRIO_PROCESS, 0)
    assert all(int(nice) == max(main, background.NICENESS) or int(nice) == main + background.NICENESS
               for _, nice in calls)
    seen.unlink()
    monkeypatch.setattr(background, "OUTPUT_PROCESS", False)
    sphlab.run(sphlab.load_case("dambreak", overrides=TINY_DAMBREAK), out=tmp_path / "thread")
    assert {int(line.split()[0]) for line in seen.read_text().splitlines()} == {os.getpid()}
    made = _output_files(tmp_path / "process")
    assert {"export/snapshots.pvd", "plots/fields.png", "plots/front_height.png"} <= set(made)
    assert sum(name.endswith(".vtu") for name in made) == 5
    assert made == _output_files(tmp_path / "thread")


def test_a_failure_in_the_hooks_process_is_the_runs_one_line_error(tmp_path, monkeypatch):
    """A write that fails in the hooks' process (here the ParaView series: disk full) stops the
    run with the one-line error of a write that fails in the run's own process, naming what could
    not be written; a hooks' process that dies (here at its first snapshot) is reported the same
    way, with its exit code, and the run does not wait for it forever."""
    import errno
    import os

    import sphlab.io.export
    from sphlab.case_outputs import CaseOutputs
    from sphlab.simulation.errors import WriteError

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(sphlab.io.export, "export_vtk", full)
    with pytest.raises(WriteError, match=r"cannot write \S*export: no space left on device \(disk full\)"):
        sphlab.run(sphlab.load_case("dambreak", overrides=TINY_DAMBREAK), out=tmp_path / "full")
    assert _children() == []
    monkeypatch.undo()
    run_pid = os.getpid()

    def die(self, *args):
        if os.getpid() != run_pid:
            os._exit(3)

    monkeypatch.setattr(CaseOutputs, "on_snapshot", die)
    with pytest.raises(WriteError, match=r"the output process ended before the outputs were made \(exit code 3\)"):
        sphlab.run(sphlab.load_case("dambreak", overrides=TINY_DAMBREAK), out=tmp_path / "dead")
    assert _children() == []
    assert len(list_snapshots(tmp_path / "dead")) == 5  # the run's own files are all there


def _job_pid(fail: bool = False):
    import os
    if fail:
        raise ValueError(f"job failed in {os.getpid()}")
    return os.getpid()


def test_side_by_side_runs_each_job_but_the_first_in_a_process_of_its_own(monkeypatch):
    """The end of a run draws the case's figures and the animation side by side: each job but the
    first in a forked child, the first here; the outcomes come back in the jobs' order, a failure
    as the exception with the child's text; where the process cannot fork (another thread),
    one after the other here."""
    import functools
    import os

    from sphlab.io import background
    monkeypatch.setattr(background.threading, "active_count", lambda: 1)  # (the suite may hold threads)
    jobs = [_job_pid, _job_pid, functools.partial(_job_pid, fail=True), _job_pid]
    outcomes = background.side_by_side(jobs)
    assert [ok for ok, _ in outcomes] == [True, True, False, True]
    pids = [value for ok, value in outcomes if ok]
    assert pids[0] == os.getpid() and len(set(pids)) == 3 and os.getpid() not in pids[1:]
    failure = outcomes[2][1]
    assert isinstance(failure, ValueError) and "job failed in" in str(failure)
    assert str(os.getpid()) not in str(failure)  # raised in a child
    assert _children() == []
    monkeypatch.setattr(background.threading, "active_count", lambda: 2)
    assert [value for _, value in background.side_by_side(jobs[:2])] == [os.getpid()] * 2


def _sleep_then_write(path: Path):
    import time
    time.sleep(1.0)
    path.write_text("written")


def _interrupt():
    raise KeyboardInterrupt


def test_side_by_side_ends_its_children_when_interrupted(tmp_path, monkeypatch):
    """Ctrl-C in the job that runs here (the children ignore it) ends the children and waits for
    them before the interruption goes on: no child is left running or unreaped, and none finishes
    its job afterwards."""
    import functools
    import time

    from sphlab.io import background
    monkeypatch.setattr(background.threading, "active_count", lambda: 1)
    late = tmp_path / "late.txt"
    with pytest.raises(KeyboardInterrupt):
        background.side_by_side([_interrupt, functools.partial(_sleep_then_write, late)])
    assert _children() == []
    time.sleep(1.5)
    assert not late.exists()


def test_a_figure_that_fails_beside_the_others_is_the_runs_one_line_error(tmp_path, monkeypatch):
    """The dam break's two figures are drawn side by side (the second in a process of its own): a
    failure of the second (here: disk full) is the run's one-line error naming the plots, as a
    failure of the first is, and the first is still drawn."""
    import dataclasses
    import errno

    from sphlab.cases.dambreak import figures
    from sphlab.simulation.errors import WriteError

    def full(run_dir):
        raise OSError(errno.ENOSPC, "No space left on device")

    parts = figures.PRESENTATION.figure_parts
    assert parts == (figures.fields_figure, figures.front_height_figure)
    from sphlab import registry
    monkeypatch.setitem(registry.PRESENTATIONS, "dambreak",
                        dataclasses.replace(figures.PRESENTATION, figure_parts=(parts[0], full)))
    with pytest.raises(WriteError, match=r"cannot write \S*plots: no space left on device \(disk full\)"):
        sphlab.run(sphlab.load_case("dambreak", overrides=TINY_DAMBREAK), out=tmp_path / "full")
    assert (tmp_path / "full" / "plots" / "fields.png").is_file()
    assert _children() == []


def test_the_result_is_given_before_the_outputs_are_made(tmp_path):
    """A callback ``AtEnd`` (how ``on_result`` of :func:`sphlab.run` reaches the run) is called
    once the summary is written and before the outputs' end of run (figures, animation, report),
    so that a command can show the result at once; a failure of the callback does not stop the
    outputs. Fails when it is called after the outputs, or not at all, or when its failure drops
    them."""
    from sphlab.io.background import OutputHooks
    from sphlab.simulation import AtEnd, Simulation

    order = []

    class Recording(OutputHooks):
        def after_run(self, run_dir, wait, writing, log):
            order.append(("outputs", (run_dir / "summary.json").is_file()))

    case = sphlab.load_case("plate", overrides={"geometry.np": 8, "time.t_end": 0.001, "time.dt": 1e-5,
                                                "output.plots": False})
    sim = Simulation(case, tmp_path / "run", progress=False, outputs=Recording())
    sim.add_callback("show", lambda s: order.append(("result", s.result().summary["status"], s.run_dir)), AtEnd())
    sim.run()
    assert order == [("result", "ok", tmp_path / "run"), ("outputs", True)]

    # a failure to show the result (e.g. a full disk under stdout) is a warning: the outputs are still made
    def failing(sim):
        raise OSError(28, "No space left on device")

    order.clear()
    lines: list[str] = []
    sim = Simulation(case, tmp_path / "again", progress=False, log=lines.append, outputs=Recording())
    sim.add_callback("show", failing, AtEnd())
    assert sim.run().summary["status"] == "ok"
    assert order == [("outputs", True)]
    assert any(line.startswith("warning: callback 'show' at the end of the run failed: OSError") for line in lines), lines


class _UnpicklableError(Exception):
    """An exception that pickle cannot send, with or without tblib's exception pickling (which
    importing Dask's ``distributed`` installs for every exception class defined by then, as in
    the whole suite, and which rebuilds exceptions that plain pickle cannot): it holds a lock."""

    def __init__(self, text):
        super().__init__(text)
        self.lock = threading.Lock()


def test_a_hooks_failure_outside_a_write_comes_back_with_its_text(tmp_path):
    """Hooks that fail in their process outside any ``writing(...)`` (here with an exception pickle
    cannot send) stop the run with that failure's text, and their log lines reach the run's
    log first."""
    import os

    from sphlab.io.background import OutputHooks
    from sphlab.simulation import Simulation

    class Failing(OutputHooks):
        in_process = True

        def after_run(self, run_dir, wait, writing, log):
            log(f"after the run in {os.getpid()}")
            raise _UnpicklableError("this and that")

    lines: list[str] = []
    case = sphlab.load_case("plate", overrides={"geometry.np": 8, "time.t_end": 0.001, "time.dt": 1e-5,
                                                "output.plots": False})
    with pytest.raises(RuntimeError, match="_UnpicklableError: this and that"):
        Simulation(case, tmp_path / "run", log=lines.append, outputs=Failing()).run()
    (line,) = [line for line in lines if line.startswith("after the run in ")]
    assert int(line.split()[-1]) != os.getpid()
    assert _children() == []
