"""The Dask cluster a sweep runs on: a LocalCluster of single-threaded worker processes (started
with SIGINT ignored, so that only the client acts on Ctrl-C) or any client or scheduler address
given, its dashboard's address, and the check that every worker sees the sweep's folder.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import uuid
from pathlib import Path

from ..config import CaseError

WORKER_ENV = {"SPHLAB_THREADS": "1", "OMP_NUM_THREADS": "1"}  # one core per run (see task_threads)


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:
        return max(os.cpu_count() or 1, 1)


def local_client(workers: int | None = None):
    """A LocalCluster of ``workers`` single-threaded worker processes (default one per core),
    each with one Numba thread, and its client."""
    from distributed import Client, LocalCluster
    n = workers or default_workers()
    with _workers_ignore_sigint():
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               env=dict(WORKER_ENV), silence_logs=50)
    return Client(cluster), cluster


@contextlib.contextmanager
def dask_client(client=None, *, workers: int | None = None, scheduler: str | None = None):
    """The client to run on: ``client`` as it is (left open); else one connected to
    ``scheduler``; else a LocalCluster of ``workers`` processes (:func:`local_client`). What this
    makes, it shuts down at the end of the ``with`` block."""
    if client is not None:
        yield client
        return
    cluster = None
    if scheduler is not None:
        from distributed import Client
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise CaseError(f"--scheduler {scheduler}: no Dask scheduler answers there ({exc.__class__.__name__})") \
                from None
    else:
        client, cluster = local_client(workers)
    try:
        yield client
    finally:
        _close(client, cluster)


@contextlib.contextmanager
def _workers_ignore_sigint():
    """Start the worker processes with SIGINT ignored (a disposition they inherit, which Python
    and asyncio keep): Ctrl-C at a terminal reaches every process of its group, and only this
    one, the client, is to act on it (by stopping the runs with their checkpoints)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def dashboard(client) -> str:
    """Where the cluster's dashboard is (it needs bokeh)."""
    import importlib.util
    if importlib.util.find_spec("bokeh") is None:
        return "no dashboard (pip install bokeh for one)"
    return f"dashboard {client.dashboard_link}"


def check_shared_folder(client, out: Path) -> None:
    """Every worker must see ``out`` (a shared file system): each reads a token written here."""
    token = uuid.uuid4().hex
    probe = out / f".sweep-probe-{token}"
    probe.write_text(token, encoding="utf-8")
    try:
        def sees(path: str, expected: str) -> bool:
            try:
                return Path(path).read_text(encoding="utf-8") == expected
            except OSError:
                return False
        seen = client.run(sees, str(probe.resolve()), token)
    finally:
        probe.unlink(missing_ok=True)
    blind = [w for w, ok in seen.items() if not ok]
    if blind:
        raise CaseError(f"the workers {', '.join(blind)} cannot read {out.resolve()}: a sweep needs a folder "
                        f"every worker sees (a shared file system); choose -o on one")


def _close(client, cluster) -> None:
    try:
        client.close()
    finally:
        if cluster is not None:
            cluster.close()
