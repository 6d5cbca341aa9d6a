"""Parameter sweeps on Dask: every combination of the varied values, each an ordinary run folder.

``sphlab sweep CASE --vary KEY=V1,V2 ... -o DIR`` (and :func:`sweep` from Python) runs the
Cartesian product of the varied values on a ``dask.distributed`` cluster: by default a
LocalCluster with one single-threaded worker process per core, or any cluster a scheduler
address or a :class:`distributed.Client` names. Each run writes ``DIR/runs/<name>/`` (the name
says its values) exactly as ``sphlab run`` with the same ``--set`` values would, bit for bit,
whichever worker ran it; the sweep writes ``DIR/results.csv`` (one row per run: the varied keys,
status, steps, wall time, worker, message and every metric), ``DIR/plots/`` (each metric against
each varied key) and ``DIR/report.html``.

A sweep run again skips its finished runs and resumes the interrupted ones from their
checkpoints. Ctrl-C cancels the runs not yet started, asks the running ones to stop at their next
call boundary with a checkpoint, and shuts the cluster down.
"""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import json
import math
import os
import shutil
import signal
import sys
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from .config import CaseError, parse_value
from .io.run_folder import read_summary

RESULTS_NAME = "results.csv"
RUNS_DIR = "runs"
STOP_EVENT = "sphlab-sweep-stop-{token}"  # the Dask event that asks a sweep's running runs to stop
STOP_WAIT_S = 120.0  # how long an interrupted sweep waits for its running runs to write their checkpoint
FIXED_COLUMNS = ("run", "status", "steps", "wall_s", "worker", "message")
WORKER_ENV = {"SPHLAB_THREADS": "1", "OMP_NUM_THREADS": "1"}  # one core per run (see task_threads)


@dataclass(frozen=True)
class SweepRun:
    """One combination: its folder name, the varied keys' values, every key it sets and its end time (s)."""

    name: str
    values: dict[str, Any]
    overrides: dict[str, Any]
    t_end: float = math.nan


# -- the combinations ----------------------------------------------------------------------------
def parse_vary(items: list[str]) -> dict[str, list[Any]]:
    """``KEY=V1,V2,...`` items (the values as ``--set`` reads them) to {key: [values]}."""
    out: dict[str, list[Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        parts = [p.strip() for p in text.split(",")]
        if not sep or not key or not parts or any(not p for p in parts):
            raise CaseError(f"--vary {item!r} is malformed; expected KEY=V1,V2,..., e.g. "
                            f"physics.artificial_viscosity.alpha=0.1,0.2,0.3")
        if key in out:
            raise CaseError(f"--vary {key} is given twice; give all its values in one --vary {key}=V1,V2,...")
        values = [parse_value(p) for p in parts]
        if len({json.dumps(v, sort_keys=True, default=str) for v in values}) < len(values):
            raise CaseError(f"--vary {item!r} repeats a value; expected distinct values")
        out[key] = values
    return out


def _text(value: Any) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value).lower() if isinstance(value, bool) else str(value)
    return "".join(c if c.isalnum() or c in ".+-" else "_" for c in text)


def run_name(values: dict[str, Any]) -> str:
    """A folder name that says the values: the last part of each key and its value, e.g.
    ``alpha-0.1_dx-0.0065`` (the whole key where two keys end alike)."""
    short = [k.rsplit(".", 1)[-1] for k in values]
    labels = [s if short.count(s) == 1 else k.replace(".", "-") for s, k in zip(short, values)]
    return "_".join(f"{label}-{_text(v)}" for label, v in zip(labels, values.values())) or "run"


def combinations(case: str | Path, vary: dict[str, list[Any]], fixed: dict[str, Any] | None = None) -> list[SweepRun]:
    """Every combination of the varied values (in the order given, the last key fastest), each
    checked against the case's schema before anything runs (one-line CaseError naming the key)."""
    from .cases import resolve_case
    fixed = dict(fixed or {})
    if not vary:
        raise CaseError("sweep needs at least one --vary KEY=V1,V2,...")
    both = sorted(set(vary) & set(fixed))
    if both:
        raise CaseError(f"{both[0]} is both varied (--vary) and set (--set); give it once")
    runs = []
    for combo in itertools.product(*vary.values()):
        values = dict(zip(vary, combo))
        overrides = {**fixed, **values}
        params = resolve_case(case, overrides)[1]  # raises CaseError for a bad key or value
        runs.append(SweepRun(run_name(values), values, overrides, float(params["time.t_end"])))
    names = [r.name for r in runs]
    if len(set(names)) < len(names):
        raise CaseError("two combinations give the same folder name; vary values that differ in their first "
                        "6 significant digits")
    return runs


# -- one run, on a worker ------------------------------------------------------------------------
def _worker_name() -> str:
    try:
        from distributed import get_worker
        return str(get_worker().address)
    except (ImportError, ValueError):
        return "local"


def _stop_requested(event_name: str | None) -> bool:
    if event_name is None:
        return False
    from distributed import Event
    try:
        return Event(event_name).is_set()
    except Exception:  # no scheduler to ask
        return False


def _watch_stop(sim, event_name: str | None, done: threading.Event) -> None:
    """Ask ``sim`` to stop (with a checkpoint) once the sweep's stop event is set; again every
    half second until the run ends (a request made before its loop began would be lost)."""
    if event_name is None:
        return
    from distributed import Event
    stop = Event(event_name)
    while not done.is_set():
        try:
            if stop.wait(timeout=0.5):
                sim.request_stop(signal.SIGINT)
                done.wait(0.5)
        except Exception:  # the scheduler went away: nothing more to watch
            return


def task_threads() -> None:
    """Give this task's thread the Numba thread count ``SPHLAB_THREADS`` (the local cluster's
    workers have 1: one core per run). Numba's count is per thread, and the heat scheme's loops use
    it as they find it; without this, two single-core workers ran four threads on two cores and
    each run took twice as long."""
    fixed = os.environ.get("SPHLAB_THREADS", "").strip()
    if fixed.isdigit() and int(fixed) >= 1:
        import numba
        numba.set_num_threads(min(int(fixed), numba.config.NUMBA_NUM_THREADS))


def run_one(case: str, overrides: dict[str, Any], run_dir: str, stop_event: str | None = None) -> dict[str, Any]:
    """Run one combination into ``run_dir`` (as ``sphlab run CASE --set ...`` would), or resume
    it from its checkpoint, or take the finished run as it is; returns its row. Once the sweep's
    ``stop_event`` is set, a run not yet started is not started (status "cancelled") and a
    running one stops at its next call boundary with a checkpoint (status "interrupted")."""
    from .cases import load_case
    from .io.checkpoint import list_checkpoints
    from .runner import resumed_simulation, simulation_for
    from .simulation import Diverged, Interrupted, OutputError, WriteError
    task_threads()
    folder = Path(run_dir)
    summary = read_summary(folder)
    row = {"status": "error", "steps": None, "wall_s": None, "worker": _worker_name(), "message": "", "metrics": {}}
    if summary.get("status") == "ok":
        return {**row, **_row_of(summary), "worker": None, "skipped": True}
    if _stop_requested(stop_event):
        return {**row, "status": "cancelled", "message": "the sweep was interrupted before this run started"}
    try:
        if folder.is_dir() and list_checkpoints(folder):
            sim = resumed_simulation(folder, log=lambda msg: None)
        else:
            if folder.exists():
                shutil.rmtree(folder)  # a run that never wrote a checkpoint starts again
            sim = simulation_for(load_case(case, overrides), folder, log=lambda msg: None)
        done = threading.Event()
        watcher = threading.Thread(target=_watch_stop, args=(sim, stop_event, done), daemon=True)
        watcher.start()
        try:
            result = sim.run()
        finally:
            done.set()
        return {**row, **_row_of(result.summary)}
    except (Diverged, Interrupted, WriteError) as exc:
        status = "diverged" if isinstance(exc, Diverged) else "interrupted" if isinstance(exc, Interrupted) \
            else "failed"
        return {**row, **_row_of(read_summary(folder)), "status": status, "message": str(exc)}
    except (CaseError, OutputError) as exc:
        return {**row, "status": "error", "message": str(exc)}


def _row_of(summary: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ("status", "steps", "wall_s"):
        if key in summary:
            out[key] = summary[key]
    if isinstance(summary.get("metrics"), dict):
        out["metrics"] = summary["metrics"]
    if summary.get("message"):
        out["message"] = summary["message"]
    return out


# -- the cluster ---------------------------------------------------------------------------------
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


@contextlib.contextmanager
def _ctrl_c_sets(event: threading.Event):
    """While the sweep waits for its runs, SIGINT (Ctrl-C) sets ``event`` instead of raising
    KeyboardInterrupt wherever the main thread happens to be: inside Dask's client code, which
    may catch it, the interrupt could be lost. The waiting loop looks at the event every second."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, lambda signum, frame: event.set())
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


# -- the sweep -----------------------------------------------------------------------------------
def sweep(case: str | Path, vary: dict[str, list[Any]], *, settings: dict[str, Any] | None = None,
          out: str | Path | None = None, client=None, workers: int | None = None, scheduler: str | None = None,
          progress: bool = False, log: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Run every combination of ``vary`` (with the keys of ``settings`` in every run) into
    ``out/runs/<name>/``; returns the results table (one dict per run, as ``results.csv``).

    ``client``: any ``distributed.Client``; else ``scheduler`` (an address) is connected to; else
    a LocalCluster of ``workers`` processes (default one per core) is started and shut down."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    runs = combinations(case, vary, settings)  # before anything is made
    out = Path(out) if out is not None else Path("runs") / f"sweep-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists() and not out.is_dir():
        raise CaseError(f"-o {out} is a file; expected a sweep folder (a new or existing directory)")
    case_ref = str(Path(case).resolve()) if str(case).endswith(".toml") or Path(str(case)).is_file() else str(case)
    created = not out.exists()
    with dask_client(client, workers=workers, scheduler=scheduler) as client:
        try:
            (out / RUNS_DIR).mkdir(parents=True, exist_ok=True)
            check_shared_folder(client, out)
            log(f"sweep of {len(runs)} runs on {len(client.scheduler_info().get('workers', {}))} Dask workers; "
                f"{dashboard(client)}")
            rows, interrupted = _run_all(client, case_ref, runs, out, progress, log)
            write_outputs(out, runs, rows, vary)
        except CaseError:
            if created:
                shutil.rmtree(out, ignore_errors=True)
            raise
    if interrupted:
        raise KeyboardInterrupt
    return rows


def _close(client, cluster) -> None:
    try:
        client.close()
    finally:
        if cluster is not None:
            cluster.close()


def _previous_rows(out: Path) -> dict[str, dict[str, str]]:
    try:
        with open(out / RESULTS_NAME, newline="", encoding="utf-8") as f:
            return {r["run"]: r for r in csv.DictReader(f)}
    except (OSError, KeyError, csv.Error):
        return {}


def _run_all(client, case_ref: str, runs: list[SweepRun], out: Path, progress: bool,
             log) -> tuple[list[dict[str, Any]], bool]:
    """Submit every run and collect the rows as they end; returns (rows, interrupted). On Ctrl-C
    the stop event is set: the runs not yet started are not started, the running ones stop with a
    checkpoint, and their rows are collected."""
    from distributed import Event, wait
    previous = _previous_rows(out)
    event_name = STOP_EVENT.format(token=uuid.uuid4().hex)
    stop = Event(event_name, client=client)
    futures = {}
    for r in runs:
        run_dir = str((out / RUNS_DIR / r.name).resolve())
        # pure=False: a rerun of the sweep reruns (or skips) each run itself, never a cached result
        futures[client.submit(run_one, case_ref, r.overrides, run_dir, event_name, pure=False,
                              key=f"sweep-{r.name}-{uuid.uuid4().hex[:8]}")] = r
    rows: dict[str, dict[str, Any]] = {}
    bar = _bar(len(runs), progress)

    def collect(future) -> None:
        r = futures[future]
        try:
            row = future.result()
        except Exception as exc:  # the worker died, or the task could not run
            row = {"status": "error", "steps": None, "wall_s": None, "worker": None,
                   "message": f"{exc.__class__.__name__}: {exc}", "metrics": {}}
        if row.pop("skipped", False):
            row["worker"] = previous.get(r.name, {}).get("worker") or None
        rows[r.name] = row
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{r.name}: {row['status']}", refresh=False)

    interrupted = False
    ctrl_c = threading.Event()
    try:
        pending = set(futures)
        with _ctrl_c_sets(ctrl_c):
            while pending:  # every second: Ctrl-C asked? (and with a bar, the runs' simulated time)
                try:
                    done, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = set()
                for future in done:
                    collect(future)
                if bar is not None:
                    bar.set_postfix_str(running_text(out, [futures[f] for f in pending]))
                if ctrl_c.is_set():  # (with nothing pending the stop path has nothing to stop)
                    raise KeyboardInterrupt
    except KeyboardInterrupt:
        interrupted = True
        log("sweep interrupted: the runs not started are not started, the running ones stop with a checkpoint")
        stop.set()
        left = [f for f in futures if futures[f].name not in rows]
        try:
            wait(left, timeout=STOP_WAIT_S)
        except TimeoutError:
            log(f"some runs did not stop within {STOP_WAIT_S:g} s; the cluster is shut down with them")
        for future in left:
            if future.done():
                collect(future)
    finally:
        if bar is not None:
            bar.close()
    missing = {"status": "cancelled", "steps": None, "wall_s": None, "worker": None,
               "message": "the sweep was interrupted", "metrics": {}}
    return [{"run": r.name, **r.values, **rows.get(r.name, missing)} for r in runs], interrupted


def simulated_time(run_dir: str | Path) -> float | None:
    """The simulated time (s) of a run's latest snapshot; None before its first."""
    import h5py
    from .io.snapshots import list_snapshots
    files = list_snapshots(run_dir)
    if not files:
        return None
    try:
        with h5py.File(files[-1], "r") as f:
            return float(f.attrs["t"])
    except (OSError, KeyError):
        return None


def running_text(out: Path, runs: list[SweepRun], most: int = 3) -> str:
    """Where the unfinished runs that have started are in simulated time, e.g.
    ``alpha-0.1: t = 0.12/0.3 s`` (at most ``most`` of them), for the progress bar."""
    parts = []
    for r in runs:
        folder = out / RUNS_DIR / r.name
        if read_summary(folder).get("status") == "ok":
            continue
        t = simulated_time(folder)
        if t is not None:
            parts.append(f"{r.name}: t = {t:.3g}/{r.t_end:.3g} s")
    return "; ".join(parts[:most]) + (f"; {len(parts) - most} more" if len(parts) > most else "")


def _bar(total: int, progress: bool):
    if not progress or not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="run", desc="sweep", file=sys.stderr, leave=False)


# -- the results ---------------------------------------------------------------------------------
def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return value


def results_csv(rows: list[dict[str, Any]], varied: list[str]) -> str:
    """The results table as CSV text: run, the varied keys, status, steps, wall_s, worker,
    message, then every metric (the union over the runs, in the order they first appear)."""
    metrics: list[str] = []
    for row in rows:
        for key in row.get("metrics", {}):
            if key not in metrics:
                metrics.append(key)
    columns = ["run", *varied, *FIXED_COLUMNS[1:], *metrics]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        flat = {**row, **{k: v for k, v in row.get("metrics", {}).items()}}
        writer.writerow([_cell(flat.get(c)) for c in columns])
    return buf.getvalue()


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """``results.csv`` back as rows of values (numbers as numbers, empty cells as None)."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    return [{k: _value(v) for k, v in r.items()} for r in rows]


def _value(text: str) -> Any:
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def numeric_metrics(rows: list[dict[str, Any]]) -> list[str]:
    """The metrics that are numbers in at least one run."""
    names: list[str] = []
    for row in rows:
        for key, value in row.get("metrics", {}).items():
            if isinstance(value, (int, float)) and not isinstance(value, bool) and key not in names:
                names.append(key)
    return names


def plot_results(rows: list[dict[str, Any]], vary: dict[str, list[Any]], out_dir: Path) -> list[Path]:
    """``out_dir/<metric>_vs_<key>.png``: each numeric metric against each varied key, one line per
    combination of the other varied keys."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for metric in numeric_metrics(rows):
        for key, values in vary.items():
            numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
            others = [k for k in vary if k != key]
            fig, ax = plt.subplots(figsize=(6.0, 4.0))
            for combo in itertools.product(*(vary[k] for k in others)):
                fixed = dict(zip(others, combo))
                xs, ys = [], []
                for i, v in enumerate(values):
                    row = next((r for r in rows if r[key] == v and all(r[k] == fixed[k] for k in others)), None)
                    y = row.get("metrics", {}).get(metric) if row is not None and row.get("status") == "ok" else None
                    xs.append(v if numeric else i)
                    ys.append(y if isinstance(y, (int, float)) and not isinstance(y, bool) else math.nan)
                label = ", ".join(f"{k.rsplit('.', 1)[-1]} = {fixed[k]}" for k in others) or None
                ax.plot(xs, ys, "o-", label=label)
            if not numeric:
                ax.set_xticks(range(len(values)), [str(v) for v in values])
            ax.set_xlabel(key)
            ax.set_ylabel(metric)
            ax.set_title(f"{metric} against {key.rsplit('.', 1)[-1]}")
            ax.grid(True, alpha=0.3)
            if others:
                ax.legend(fontsize=8)
            fig.tight_layout()
            path = out_dir / f"{_text(metric)}_vs_{_text(key)}.png"
            fig.savefig(path, dpi=100)
            plt.close(fig)
            written.append(path)
    return written


def report_html(out: Path, rows: list[dict[str, Any]], vary: dict[str, list[Any]], figures: list[Path]) -> str:
    """The sweep page: the table (each run linked to its own report) and the figures."""
    from .post.report import esc, fmt, image, page, table
    metrics = numeric_metrics(rows)
    headers = ["run", *vary, "status", "steps", "wall (s)", "worker", *metrics]
    body_rows = []
    for row in rows:
        report = Path(RUNS_DIR) / row["run"] / "report.html"
        name = (f'<a href="{esc(report.as_posix())}">{esc(row["run"])}</a>' if (out / report).is_file()
                else esc(row["run"]))
        status = esc(row["status"]) + (f'<br><span class="muted">{esc(row["message"])}</span>'
                                       if row.get("message") else "")
        body_rows.append([name, *(esc(fmt(row[k])) for k in vary), status, esc(fmt(row.get("steps"))),
                          esc(fmt(row.get("wall_s"))), esc(fmt(row.get("worker"))),
                          *(esc(fmt(row.get("metrics", {}).get(m))) for m in metrics)])
    ok = sum(r["status"] == "ok" for r in rows)
    body = (f"<h1>Sweep: {len(rows)} runs</h1><p>{ok} ok, {len(rows) - ok} not; varied: "
            f"{esc(', '.join(f'{k} = {list(v)}' for k, v in vary.items()))}. The table is "
            f"<code>{RESULTS_NAME}</code>.</p>"
            + table(headers, body_rows, numeric=range(len(vary) + 2, len(headers)), raw=True)
            + "<h2>Figures</h2>" + "".join(image(p, p.relative_to(out).as_posix()) for p in figures))
    return page("sphlab sweep", body)


def write_outputs(out: Path, runs: list[SweepRun], rows: list[dict[str, Any]], vary: dict[str, list[Any]]) -> None:
    """``results.csv``, ``plots/`` and ``report.html`` of the sweep."""
    from .io.atomic import atomic_write_text
    atomic_write_text(out / RESULTS_NAME, results_csv(rows, list(vary)))
    figures = plot_results(rows, vary, out / "plots")
    atomic_write_text(out / "report.html", report_html(out, rows, vary, figures))
