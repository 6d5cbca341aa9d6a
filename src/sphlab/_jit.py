"""Numba settings shared by every compiled kernel.

Compiled kernels are cached on disk so that a second run starts at once. Numba's own cache key
only looks at the file that defines a function, not at the files it calls, so an edit to
``kernels.py`` would leave a stale compiled ``schemes/wcsph/passes.py`` behind. To make that impossible the
cache lives in a folder named after a hash of every source file that holds compiled code or the
constants it reads (the files that import this module, and ``particles.py``): any edit to one of
them moves the cache to a fresh folder, and nothing stale can ever be loaded. Edits to plotting,
reporting or case set-up code keep the cache.

Set ``SPHLAB_CACHE_DIR`` to choose where the cache folders go (default: the user cache folder).
With ``NUMBA_DISABLE_JIT=1`` every kernel runs as plain Python, for stepping through with a
debugger.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba
import numpy as np

from ._cache import cache_root

_PACKAGE_DIR = Path(__file__).resolve().parent


def compiled_sources(package_dir: Path = _PACKAGE_DIR) -> list[Path]:
    """The package's source files that hold compiled code (those that import this module), this
    module, and ``particles.py`` (whose particle-kind constants the compiled loops read)."""
    found = []
    for path in sorted(package_dir.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        if path.name in ("_jit.py", "particles.py") or "_jit import" in text:
            found.append(path)
    return found


def source_hash(package_dir: Path = _PACKAGE_DIR) -> str:
    """SHA-256 (first 16 hex digits) of every source file with compiled code, plus the Numba
    version: editing any of them (a kernel, a physics term, a loop) moves the cache."""
    digest = hashlib.sha256(numba.__version__.encode())
    for path in compiled_sources(package_dir):
        digest.update(str(path.relative_to(package_dir)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


CACHE_DIR = cache_root() / f"numba-{source_hash()}"


def _configure() -> None:
    if not os.environ.get("NUMBA_CACHE_DIR"):
        try:
            CACHE_DIR.mkdir(parents=True, exist_ok=True)
            numba.config.CACHE_DIR = str(CACHE_DIR)
        except OSError:  # read-only home: compile in memory every run
            pass
    # OpenMP first: a run makes many short parallel regions, and OpenMP's cost far less than the
    # workqueue layer's
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]


_configure()


def is_cached() -> bool:
    """True when this source tree's kernels have been compiled before (index files exist)."""
    return CACHE_DIR.is_dir() and any(CACHE_DIR.rglob("*.nbi"))


FASTMATH = False
"""No fast-math in general: loops keep exact IEEE arithmetic, in the order written."""

VECTORISE = frozenset({"contract", "reassoc", "arcp"})
"""Fast-math flags of the pair loops (``@jit(parallel=True, vectorise=True)``): ``reassoc`` lets
LLVM split a particle's sums over its neighbours into SIMD lanes (partial sums added at the end),
``contract`` fuses multiply-adds. No flag assumes away NaN, infinity or signed zeros. The order
of the partial sums depends only on the code and on the number of neighbours, never on the
thread count or on where the arrays lie in memory; every run executes the cache file's code
(:func:`_from_cache_file`), so a fresh compile and a cache load give the same bits
(``tests/test_jit_cache.py``). A CPU with other vector widths sums in other lanes: last bits may
differ between machines. (What the flags gained: docs/time_stepping.md.)"""

JIT_OPTIONS = dict(cache=True, fastmath=FASTMATH, error_model="numpy", nogil=True)
"""Options of every compiled kernel: cached; no division-by-zero checks (``error_model="numpy"``;
the loops are written so that no division by zero can occur); :data:`FASTMATH`; and ``nogil``:
a compiled call releases Python's lock, so that output work can run beside it on another core
(:mod:`sphlab.io.background`)."""

njit = numba.njit
prange = numba.prange


def jit(parallel: bool = False, inline: bool = False, vectorise: bool = False):
    """Decorator for sphlab kernels: ``@jit(inline=True)`` for pair functions (kernels, physical
    terms), ``@jit(parallel=True)`` for loops, ``@jit()`` for the rest; ``vectorise=True`` for
    the pair loops (:data:`VECTORISE`; the pair functions they inline get the same flags).

    Pair functions are inlined in Numba's own IR (``inline="always"``), before LLVM sees the code:
    a loop then compiles to the same machine code whether the functions it calls were compiled
    in the same process or loaded from the cache (a cached function is linked as object code,
    which LLVM cannot inline), so its speed and its last bits never depend on what the cache held.
    """
    options = dict(JIT_OPTIONS, fastmath=set(VECTORISE)) if vectorise else JIT_OPTIONS
    return numba.njit(parallel=parallel, inline="always" if inline else "never", **options)


_ENTRY_POINTS: dict = {}
_LAST_CALL: dict = {}  # dispatcher -> (cheap key, the arguments, entry point) of its latest call


_SCALARS = (bool, int, float, np.number, np.bool_)


def _cheap_key(args, literal_positions) -> tuple:
    """What decides the compiled signature of a call, without Numba's typing: the identity of
    each array and tuple argument (the caller keeps them alive, see below), with the array's
    dtype, rank and layout; the type of each scalar and of each number of a tuple of numbers;
    the value of each literal argument."""
    key = []
    for i, a in enumerate(args):
        if i in literal_positions:
            key.append(("literal", type(a), a))
        elif isinstance(a, np.ndarray):
            key.append((id(a), a.dtype.num, a.ndim, a.flags.c_contiguous, a.flags.writeable))
        elif isinstance(a, tuple) and all(isinstance(x, _SCALARS) for x in a):
            key.append((type(a),) + tuple(type(x) for x in a))  # a tuple of numbers: by its types
        elif isinstance(a, tuple):
            key.append((id(a),))
        else:
            key.append(type(a))
    return tuple(key)


def forget_last_call(dispatcher) -> None:
    """Drop what :func:`call_with_literals` holds of ``dispatcher``'s latest call (its arguments,
    for the fast path of the next one): for a call whose arrays are not used again."""
    _LAST_CALL.pop(dispatcher, None)


def call_with_literals(dispatcher, literal_positions: tuple[int, ...], *args):
    """Call ``dispatcher(*args)`` where the arguments at ``literal_positions`` are compiled as
    constants (``numba.literally``), without paying for the literal dispatch on every call.

    Numba resolves a ``literally`` argument by failing a first typing pass and retrying, on every
    call, even when the compiled version is cached. The compiled entry point of the matching
    signature is looked up once per argument-type signature and then called directly. Typing the
    arguments costs too (a time loop takes many, tuples of arrays among them): a call with the
    very same array and tuple objects as the dispatcher's previous call (held in
    :data:`_LAST_CALL`, so their ids cannot be reused) and scalars of the same types skips it.
    The entry point is the cache file's code (:func:`_from_cache_file`). (What the two cost:
    docs/time_stepping.md.)
    """
    if numba.config.DISABLE_JIT:  # plain Python
        return dispatcher(*args)
    cheap = _cheap_key(args, literal_positions)
    last = _LAST_CALL.get(dispatcher)
    if last is not None and last[0] == cheap:
        return last[2](*args)
    types = tuple(dispatcher.typeof_pyval(a) for a in args)
    key = (dispatcher, tuple(args[i] for i in literal_positions), types)
    entry = _ENTRY_POINTS.get(key)
    if entry is not None:
        _LAST_CALL[dispatcher] = (cheap, args, entry)
        return entry(*args)
    sig = tuple(numba.types.literal(args[i]) if i in literal_positions else t for i, t in enumerate(types))
    entry = _from_cache_file(dispatcher, sig)
    _ENTRY_POINTS[key] = entry
    _LAST_CALL[dispatcher] = (cheap, args, entry)
    return entry(*args)


_LOADED: list = []  # compile results loaded from the cache files (their code must stay mapped)

_COMPILE_CHILD = """
import importlib, pickle, sys
module, name, sig = pickle.loads(sys.stdin.buffer.read())
dispatcher = getattr(importlib.import_module(module), name)
# the parallel loops' callees found in the cache link against the threading layer's symbols
# (allocate_sched...), which only a compile of a parallel loop would otherwise load
from numba.np.ufunc.parallel import _launch_threads
_launch_threads()
dispatcher.compile(sig)
"""


def _from_cache_file(dispatcher, sig: tuple):
    """The entry point of ``dispatcher`` for the argument types ``sig``, always the code of the
    cache file. Code compiled in memory and the same code written to the cache and loaded back as
    object code are not always the same machine code (with the pair loops' fast-math flags their
    sums can differ in the last bits: docs/time_stepping.md, Determinism), and a process that compiled a loop
    keeps running its in-memory version. So a function missing from the cache is compiled in a
    child process, which writes the cache file, and this process loads it: a run gives the same
    bits whether its kernels were compiled first or found in the cache. Where the child cannot
    write the cache (a read-only cache folder), or for a function that is not a module-level
    name a child could import, this process compiles in memory."""
    import pickle
    import subprocess
    import sys
    loaded = dispatcher._cache.load_overload(sig, dispatcher.targetctx)
    module, name = dispatcher.py_func.__module__, dispatcher.py_func.__name__
    if loaded is None and getattr(sys.modules.get(module), name, None) is not dispatcher:
        return dispatcher.compile(sig)  # not a module-level kernel that a child could import
    if loaded is None:
        try:
            payload = pickle.dumps((module, name, sig))
            # the child finds the package where this process found it, and the same cache folder
            env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p),
                       SPHLAB_CACHE_DIR=str(cache_root()))
            subprocess.run([sys.executable, "-c", _COMPILE_CHILD], input=payload, check=True, env=env,
                           capture_output=True, timeout=3600)
        except (subprocess.SubprocessError, OSError, pickle.PicklingError) as exc:
            import warnings
            detail = getattr(exc, "stderr", None)
            detail = detail.decode(errors="replace").strip().splitlines()[-1:] if detail else [str(exc)]
            warnings.warn(f"compiling {name} in a child process failed "
                          f"({detail[0] if detail else type(exc).__name__}); compiling it here instead, "
                          "so this first run may differ from later ones in the last bits", RuntimeWarning,
                          stacklevel=2)
        loaded = dispatcher._cache.load_overload(sig, dispatcher.targetctx)
    if loaded is None:
        return dispatcher.compile(sig)
    _LOADED.append(loaded)  # the loaded code lives as long as its compile result
    return loaded.entry_point


SERIAL_BELOW = 1000
"""Particle count below which the loops run on one thread: a parallel region has a fixed cost,
and with fewer particles a second thread saves less than that (and waiting for a busy core costs
far more)."""


def threads_for(n: int, serial_below: int = SERIAL_BELOW) -> int:
    """Number of threads for loops over ``n`` particles (results do not depend on it): one below
    ``serial_below`` particles."""
    return 1 if n < serial_below else numba.config.NUMBA_NUM_THREADS


class ThreadChooser:
    """The thread count of a run's compiled calls, chosen by timing them.

    Two threads pay only when both cores are free: when another process holds a core, every
    barrier of a parallel loop waits for the descheduled thread, and a step can take many times
    longer than on one thread. Results do not depend on the thread count (the loops are in gather
    form), so the chooser may switch freely: it times a few calls with each count, keeps the
    faster (time per step), and tries the other one again every ``RETRY`` calls, so that a run
    follows the machine's load. Below ``serial_below`` particles (:data:`SERIAL_BELOW`), or
    with one thread allowed, it never tries more than one. ``SPHLAB_THREADS=N`` in the
    environment fixes the count at N (at most Numba's ``NUMBA_NUM_THREADS``), whatever the size.
    """

    TRIALS = 2  # calls per candidate before choosing
    RETRY = 40  # calls between two tries of the other candidate

    def __init__(self, n: int, serial_below: int = SERIAL_BELOW):
        most = threads_for(n, serial_below)
        fixed = os.environ.get("SPHLAB_THREADS", "").strip()
        if fixed:
            try:
                most = max(1, min(int(fixed), numba.config.NUMBA_NUM_THREADS))
            except ValueError:
                raise ValueError(f"SPHLAB_THREADS = {fixed!r}; expected a whole number of threads") from None
        self.candidates = [most] if most <= 1 or fixed else [most, 1]
        self.per_step = {k: [] for k in self.candidates}
        self.current = self.candidates[0]
        self.calls = 0
        self._trying: int | None = None

    def pick(self) -> int:
        """The thread count of the next call."""
        self.calls += 1
        if len(self.candidates) == 1:
            return self.current
        untried = [k for k in self.candidates if len(self.per_step[k]) < self.TRIALS]
        if untried:
            self._trying = untried[0]
        elif self.calls % self.RETRY == 0:
            self._trying = next(k for k in self.candidates if k != self.current)
        else:
            self._trying = None
        return self._trying if self._trying is not None else self.current

    def record(self, threads: int, seconds: float, steps: int) -> None:
        """The wall time of a call made with ``threads`` (calls of no step, or the first call,
        which includes loading the compiled code, are not recorded by the caller)."""
        if len(self.candidates) == 1 or steps <= 0:
            return
        times = self.per_step[threads]
        times.append(seconds / steps)
        del times[:-self.TRIALS]  # the latest measurements only: the load changes
        if all(len(self.per_step[k]) >= self.TRIALS for k in self.candidates):
            self.current = min(self.candidates, key=lambda k: min(self.per_step[k]))
