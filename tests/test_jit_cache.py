"""The compiled-kernel cache: keyed by the compiled sources, so no stale code is ever loaded."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from numba import literally

from sphlab import _jit


def _copy_package(tmp_path: Path) -> Path:
    dst = tmp_path / "sphlab"
    shutil.copytree(Path(_jit.__file__).parent, dst, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def test_every_module_with_compiled_code_is_hashed():
    names = {p.relative_to(Path(_jit.__file__).parent).as_posix() for p in _jit.compiled_sources()}
    for required in ("schemes/wcsph/passes.py", "vectors.py", "kernels.py", "neighbours.py", "schemes/heat.py", "integrators.py",
                     "particles.py", "boundaries.py", "physics/momentum.py", "physics/eos.py"):
        assert required in names


def test_editing_a_physics_term_moves_the_cache(tmp_path):
    pkg = _copy_package(tmp_path)
    before = _jit.source_hash(pkg)
    assert before == _jit.source_hash(pkg)  # stable
    term = pkg / "physics" / "momentum.py"
    term.write_text(term.read_text() + "\n# an edit\n")
    assert _jit.source_hash(pkg) != before


def test_editing_plotting_code_keeps_the_cache(tmp_path):
    pkg = _copy_package(tmp_path)
    before = _jit.source_hash(pkg)
    plots = pkg / "post" / "plotting.py"
    plots.write_text(plots.read_text() + "\n# an edit\n")
    assert _jit.source_hash(pkg) == before


# -- a freshly compiled run against a cache-loaded one, bit for bit -------------------------------

TINY = ["dambreak", "--set", "geometry.dx=0.0114", "--set", "geometry.tank_length=0.3", "--set", "time.t_end=0.01",
        "--set", "output.every=0.005", "--set", "output.plots=false", "--set", "output.vtk=false", "--quiet"]
# viscosity off: a case whose rates pass is another compiled variant (another ``terms``), so that
# when the default case then compiles, the functions it shares with this one come from the cache
INVISCID = ["--set", "physics.nu=0"]


def _run(cache_dir: Path, out: Path, *extra: str) -> None:
    import os
    import subprocess
    import sys
    env = dict(os.environ, SPHLAB_CACHE_DIR=str(cache_dir))
    env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-m", "sphlab.cli", "run", *TINY, *extra, "-o", str(out)], env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr


def _bits(run_dir: Path) -> list[tuple[str, bytes]]:
    from sphlab.io.snapshots import list_snapshots, read_snapshot
    found = []
    for path in list_snapshots(run_dir):
        t, step, data = read_snapshot(path)
        found.append((f"t={t!r} step={step}", b""))
        found.extend((f"{path.name}:{name}", np.ascontiguousarray(arr).tobytes()) for name, arr in data.items())
    return found


def test_fresh_compile_and_cache_load_give_the_same_bits(tmp_path):
    """Three processes run the same tiny dam break: one compiles everything into an empty cache,
    one loads it all from that cache, and one compiles it into a cache that already holds the
    functions it shares with another variant (compiled before it by a fourth, inviscid run). All
    three give the same snapshots to the last bit (bytes compared, so -0.0 and 0.0 differ)."""
    fresh, cached, mixed = tmp_path / "fresh", tmp_path / "cached", tmp_path / "mixed"
    _run(tmp_path / "cache-a", fresh)
    _run(tmp_path / "cache-a", cached)
    _run(tmp_path / "cache-b", tmp_path / "inviscid", *INVISCID)
    _run(tmp_path / "cache-b", mixed)
    reference = _bits(fresh)
    assert len(reference) > 10
    assert _bits(cached) == reference
    assert _bits(mixed) == reference


def test_a_run_executes_the_cache_files_code_even_on_a_cold_cache(tmp_path):
    """On an empty cache a run's time loops are compiled in a child process and loaded from the
    files it wrote: the run's own process compiles none of them (code compiled in memory can
    differ in the last bits from its copy in the cache, which every later run executes)."""
    import os
    import subprocess
    import sys
    script = ("import sys, sphlab; from sphlab import _jit; from sphlab.schemes.wcsph import stepper as fluid; "
              "sphlab.run(sphlab.load_case('dambreak', overrides={'geometry.dx': 0.0114, 'geometry.tank_length': 0.3, "
              "'time.t_end': 0.002, 'output.plots': False, 'output.vtk': False}), out=sys.argv[1]); "
              "print(sum(fluid.advance_fluid._cache_misses.values()), sum(fluid.evaluate_once._cache_misses.values()), "
              "len(_jit._LOADED))")
    env = dict(os.environ, SPHLAB_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", script, str(tmp_path / "run")], env=env, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    assert "RuntimeWarning" not in done.stderr, done.stderr  # the child compile did not fail
    misses_loop, misses_once, loaded = map(int, done.stdout.split()[-3:])
    assert (misses_loop, misses_once) == (0, 0)  # nothing compiled in the run's process
    assert loaded == 1  # the time loop (which makes the snapshots' free-surface fields too), from its cache file


def test_the_kernels_run_as_plain_python_with_the_jit_disabled(tmp_path):
    """``NUMBA_DISABLE_JIT=1`` (stepping through the kernels with a debugger) runs the same time
    loop as plain Python: 10 steps of a tiny dam break agree with the compiled run to 1e-12 of
    each field's scale (the same operations; only the vectorised sums add in another order, a
    few roundings of 1e-16 per step)."""
    import os
    import subprocess
    import sys

    from sphlab.io.snapshots import list_snapshots, read_snapshot
    argv = ["dambreak", "--set", "geometry.dx=0.0114", "--set", "geometry.tank_length=0.3", "--set", "time.t_end=0.002",
            "--set", "output.every=0.001", "--set", "output.plots=false", "--set", "output.vtk=false", "--quiet"]
    finals = []
    for name, extra in (("plain", {"NUMBA_DISABLE_JIT": "1"}), ("compiled", {})):
        env = dict(os.environ, **extra)  # the suite's cache: the compiled run loads what other tests compiled
        done = subprocess.run([sys.executable, "-m", "sphlab.cli", "run", *argv, "-o", str(tmp_path / name)], env=env,
                              capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, done.stderr
        t, step, data = read_snapshot(list_snapshots(tmp_path / name)[-1])
        finals.append((t, step, data))
    (t_a, step_a, a), (t_b, step_b, b) = finals
    assert (t_a, step_a) == (t_b, step_b) and step_a >= 5
    for field in ("x", "v", "rho", "p"):
        scale = float(np.max(np.abs(b[field])))
        assert np.max(np.abs(a[field] - b[field])) <= 1e-12 * scale, field


# -- the thread count chosen by timing ------------------------------------------------------------

def test_thread_chooser_keeps_the_faster_count_and_follows_the_load(monkeypatch):
    """After TRIALS timed calls of each candidate the chooser keeps the faster (per step), tries
    the other again every RETRY calls, and switches when the other has become faster."""
    import numba
    monkeypatch.delenv("SPHLAB_THREADS", raising=False)
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 2)
    chooser = _jit.ThreadChooser(10 * _jit.SERIAL_BELOW)
    assert set(chooser.candidates) == {1, 2}
    cost = {1: 2e-3, 2: 1e-3}  # s per step: two threads pay
    picks = []
    for _ in range(3 * chooser.RETRY):
        k = chooser.pick()
        picks.append(k)
        chooser.record(k, cost[k] * 100, 100)
    trials = 2 * chooser.TRIALS
    assert sorted(picks[:trials]) == [1] * chooser.TRIALS + [2] * chooser.TRIALS
    settled = picks[trials:]
    assert settled.count(1) <= 3 and chooser.current == 2  # one retry of one thread per RETRY calls
    cost[2] = 5e-3  # another process takes a core: two threads now lose
    for _ in range(3 * chooser.RETRY):
        k = chooser.pick()
        chooser.record(k, cost[k] * 100, 100)
    assert chooser.current == 1
    # below SERIAL_BELOW particles, or with SPHLAB_THREADS, only one count is ever tried
    assert _jit.ThreadChooser(_jit.SERIAL_BELOW // 2).candidates == [1]
    # the heat scheme's own bound: the plate at np = 90 on one thread, at np = 250 timed
    from sphlab.schemes.heat import HEAT_SERIAL_BELOW
    assert HEAT_SERIAL_BELOW > 90 * 90
    assert _jit.ThreadChooser(90 * 90, serial_below=HEAT_SERIAL_BELOW).candidates == [1]
    assert _jit.ThreadChooser(250 * 250, serial_below=HEAT_SERIAL_BELOW).candidates == [2, 1]
    monkeypatch.setenv("SPHLAB_THREADS", "2")
    assert _jit.ThreadChooser(10).candidates == [2]
    assert _jit.ThreadChooser(90 * 90, serial_below=HEAT_SERIAL_BELOW).candidates == [2]


def _scaled(values, factor):
    """factor * values, with ``factor`` a compile-time constant (the literal dispatch)."""
    literally(factor)
    return values * factor


def test_literal_calls_follow_their_arguments():
    """The fast path of ``call_with_literals`` (no re-typing when a call passes the same objects
    as the previous one) still dispatches on what changed: another literal value, another array
    of another dtype, another array object of the same type, a scalar of another type."""
    import numba
    f = numba.njit(_scaled)
    a = np.arange(4.0)
    assert np.array_equal(_jit.call_with_literals(f, (1,), a, 3), 3.0 * a)
    assert np.array_equal(_jit.call_with_literals(f, (1,), a, 3), 3.0 * a)  # the fast path
    assert np.array_equal(_jit.call_with_literals(f, (1,), a, 5), 5.0 * a)  # another literal
    b = np.arange(4, dtype=np.int64)
    out = _jit.call_with_literals(f, (1,), b, 5)
    assert out.dtype == np.int64 and np.array_equal(out, 5 * b)  # another dtype: its own variant
    c = np.arange(4.0) + 1.0
    assert np.array_equal(_jit.call_with_literals(f, (1,), c, 5), 5.0 * c)  # another array


@pytest.mark.parametrize("dim", [2, 3])
def test_neighbour_lists_are_wide_enough_for_a_full_block(dim):
    """The per-thread neighbour lists of the pair loops hold every candidate of a block of
    (2 REACH + 1)^dim cells: the work array when its width suffices, a wider one otherwise (the
    loops write without bounds checks, so a list too short would overwrite memory silently)."""
    from sphlab.schemes.wcsph import NEAR_WIDTH
    from sphlab.schemes.wcsph.pairs import near_buffer
    from sphlab.neighbours import REACH
    block = (2 * REACH + 1) ** dim
    near = np.zeros((2, NEAR_WIDTH), np.int64)
    few = NEAR_WIDTH // block
    assert near_buffer.py_func(near, np.array([few]), 10**6, dim) is near
    wide = near_buffer.py_func(near, np.array([few + 1]), 10**6, dim)
    assert wide.shape == (2, block * (few + 1))
    # never wider than the particles there are (the direct search: one cell holds them all)
    assert near_buffer.py_func(near, np.array([5000]), 300, dim).shape == (2, 300)


def test_a_second_process_loads_the_heat_weights_instead_of_adding_an_entry(tmp_path):
    """A compiled function that took the kernel as a function argument got a new cache entry in
    every process (a dispatcher type in its key never matches another process's), and once many
    processes (a sweep's workers) had added theirs, saving the index failed ("underlying object has
    vanished") and the plate stopped running. With the kernel as a compile-time code, the second
    process finds the first one's entry."""
    import os
    import subprocess
    import sys
    env = dict(os.environ, SPHLAB_CACHE_DIR=str(tmp_path))
    env.pop("NUMBA_CACHE_DIR", None)
    code = ("import sphlab; c = sphlab.load_case('plate', overrides={'geometry.np': 8}); "
            "c.scheme.prepare(c.particles)")
    for _ in range(2):
        done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
    entries = list(tmp_path.rglob("*_conduction_weights*.nbc"))
    assert len(entries) == 1, [p.name for p in entries]
