"""Parameter studies: the plate's error and cost against resolution and kernel.

:func:`plate_study` repeats the paper's Figures 7 and 8 (section 4.1): the heat-diffusion plate
is run to steady state for every kernel and every number of particles per side ``np``, and each
run's maximum absolute error against the Fourier series and its computing time are recorded. Every
run takes the paper's step, dt = 1e-5 s (:data:`PAPER_DT`), so that the computing times compare
with its Figure 8.
Both virtual-particle arrangements can be studied (``boundary.virtual``): ``"contour"`` (the
paper's, one row of particles on the contour) and ``"layered"`` (mirrored ghost layers, the
default of the plate case).

Output, in the study folder (default ``runs/study-plate-<timestamp>/``):

* ``study.csv``: one row per run, the columns of :data:`COLUMNS`;
* ``study.json``: the settings, the rows and the snapshot-cost check;
* ``error_vs_np.png`` (Figure 7) and ``cpu_time_vs_np.png`` (Figure 8), one panel per arrangement;
* ``runs/``: the run folder of every run (case.toml, summary.json, first and last snapshot).

Snapshots cost time (each one is an HDF5 file written and flushed to disk), so the study writes
only the first and the last state of each run (``output.every`` = :data:`STUDY_OUTPUT_EVERY`).
The compiled kernels are loaded (or compiled) before the first timed run, so that no run's time
includes the JIT.

>>> from sphlab.study import plate_study
>>> rows = plate_study(quick=True)  # np 20 and 30, two kernels, both arrangements
"""

from __future__ import annotations

import csv
import io
import math
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Iterable

from .cases import load_case
from .io.atomic import atomic_write_json, atomic_write_text
from .io.run_folder import read_summary
from .kernels import KERNELS
from .runner import run
from .simulation import Diverged, default_run_dir
from .sweeps import dask_client, task_threads

KERNEL_NAMES = tuple(KERNELS)
"""The five kernels of the paper's Table 1."""
PAPER_NPS = (50, 60, 70, 80, 90)
"""Particles per side in the paper's Figures 7 and 8."""
QUICK_NPS = (20, 30)
QUICK_KERNELS = ("cubic_spline", "quintic_spline")
ARRANGEMENTS = ("contour", "layered")
"""Virtual-particle arrangements: the paper's first."""
PAPER_DT = 1.0e-5
"""Time step of the study runs (s), the paper's: its Figure 8 is CPU time at this step (the plate
case's own default is the stability limit, which grows as dx^2); ``overrides`` may change it."""
STUDY_OUTPUT_EVERY = 1.0e3
"""Snapshot interval of the study runs (s of simulated time): beyond any end time, so only the
initial and the final state are written."""

COLUMNS = (
    "kernel", "virtual", "np", "real_particles", "virtual_particles", "mean_neighbours",
    "steps", "dt", "t_end", "t_steady", "status",
    "max_abs_error", "max_abs_error_interior", "reference",
    "wall_s", "stepping_s", "first_call_s", "cpu_s", "snapshots",
)
"""Columns of ``study.csv``. ``wall_s``: the run's wall time (summary.json); ``stepping_s``: the
time loop alone; ``first_call_s``: its first call (loading compiled kernels); ``cpu_s``: the
process CPU time of the run, all threads (the paper reports CPU time); ``t_steady``: empty when
the run ended at ``time.t_end`` before steady state (errors then against the transient series)."""


def _warm_up(kernel: str) -> None:
    """Load (or compile) the plate's kernels for ``kernel`` outside any timed run."""
    case = load_case("plate", overrides={"geometry.np": 8, "physics.kernel": kernel})
    scheme, particles = case.scheme, case.particles
    scheme.prepare(particles)
    scheme.set_dt(float(case.dt) if case.dt != "auto" else None)
    scheme.advance(particles, 0.0, 1.0, 2)


def _warm_up_all(kernels: list[str]) -> None:
    task_threads()
    for kernel in kernels:
        _warm_up(kernel)


def _run_one(kernel: str, arrangement: str, n: int, run_dir: str | Path,
             overrides: dict[str, Any]) -> dict[str, Any]:
    """One run of the study (on a worker), its row."""
    task_threads()
    run_dir = Path(run_dir)
    values = {"geometry.np": n, "physics.kernel": kernel, "boundary.virtual": arrangement,
              "output.plots": False, "output.vtk": False, "output.every": STUDY_OUTPUT_EVERY}
    values.update(overrides)
    case = load_case("plate", overrides=values)
    row: dict[str, Any] = {c: None for c in COLUMNS}
    counts = case.particles.counts()
    row.update(kernel=kernel, virtual=arrangement, np=n, real_particles=counts["fluid"],
               virtual_particles=counts["virtual"])
    cpu0 = time.process_time()
    try:
        result = run(case, out=run_dir)
    except Diverged as exc:
        row.update(status=f"diverged: {exc}", cpu_s=time.process_time() - cpu0)
        summary = read_summary(run_dir)
        if summary:
            row.update(steps=summary.get("steps"), wall_s=summary.get("wall_s"),
                       stepping_s=summary.get("stepping_s"), first_call_s=summary.get("first_call_s"))
        return row
    cpu = time.process_time() - cpu0
    s, m = result.summary, result.summary["metrics"]
    steady = m.get("t_steady") is not None
    row.update(
        mean_neighbours=m.get("mean_neighbours"), steps=s["steps"], dt=s.get("dt"), t_end=s["t_end"],
        t_steady=m.get("t_steady"), status="steady" if steady else "t_end reached",
        max_abs_error=m["max_abs_error"], max_abs_error_interior=m.get("max_abs_error_interior"),
        reference=m.get("reference"), wall_s=s["wall_s"], stepping_s=s.get("stepping_s"),
        first_call_s=s.get("first_call_s"), cpu_s=cpu,
        snapshots=len(list((Path(run_dir) / "snapshots").glob("snapshot_*.h5"))),
    )
    return row


def _csv_text(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        writer.writerow(["" if row.get(c) is None else (repr(row[c]) if isinstance(row[c], float) else row[c])
                         for c in COLUMNS])
    return buf.getvalue()


def read_study_csv(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a ``study.csv`` with numbers as numbers (empty cells as None)."""
    ints = {"np", "real_particles", "virtual_particles", "steps", "snapshots"}
    floats = {"mean_neighbours", "dt", "t_end", "t_steady", "max_abs_error", "max_abs_error_interior",
              "wall_s", "stepping_s", "first_call_s", "cpu_s"}
    out = []
    with open(path, newline="") as f:
        for raw in csv.DictReader(f):
            row: dict[str, Any] = {}
            for key, text in raw.items():
                if text == "":
                    row[key] = None
                elif key in ints:
                    row[key] = int(text)
                elif key in floats:
                    row[key] = float(text)
                else:
                    row[key] = text
            out.append(row)
    return out


def _fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return format(value, spec)


def format_table(rows: list[dict[str, Any]]) -> str:
    """The study as a text table, one line per run."""
    head = (f"{'kernel':<15} {'virtual':<8} {'np':>3} {'particles':>9} {'steps':>7} {'t_steady':>8} "
            f"{'max err':>9} {'interior':>9} {'wall s':>8} {'solver s':>8} {'cpu s':>8}  status")
    lines = [head, "-" * len(head)]
    for r in rows:
        n_total = (r.get("real_particles") or 0) + (r.get("virtual_particles") or 0)
        status = r.get("status") or ""
        lines.append(
            f"{r['kernel']:<15} {r['virtual']:<8} {r['np']:>3} {n_total:>9} {_fmt(r.get('steps'), 'd'):>7} "
            f"{_fmt(r.get('t_steady'), '.4f'):>8} {_fmt(r.get('max_abs_error'), '.4g'):>9} "
            f"{_fmt(r.get('max_abs_error_interior'), '.4g'):>9} {_fmt(r.get('wall_s'), '.2f'):>8} "
            f"{_fmt(r.get('stepping_s'), '.2f'):>8} {_fmt(r.get('cpu_s'), '.2f'):>8}  "
            f"{status if len(status) < 60 else status[:57] + '...'}")
    return "\n".join(lines)


def plot_study(rows: list[dict[str, Any]], out_dir: str | Path) -> list[Path]:
    """Figure 7 (maximum error against np) and Figure 8 (computing time against np), one line
    per kernel, one panel per virtual-particle arrangement."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .io.atomic import atomic_path

    out_dir = Path(out_dir)
    arrangements = [a for a in ARRANGEMENTS if any(r["virtual"] == a for r in rows)]
    kernels = [k for k in KERNEL_NAMES if any(r["kernel"] == k for r in rows)]
    if not arrangements or not kernels:
        return []
    colours = {k: f"C{i}" for i, k in enumerate(KERNEL_NAMES)}
    names = {"contour": "contour virtual particles (the paper's)", "layered": "layered virtual particles"}

    def series(arrangement, kernel, key):
        pts = sorted((r["np"], r[key]) for r in rows
                     if r["virtual"] == arrangement and r["kernel"] == kernel and r.get(key) is not None)
        return [p[0] for p in pts], [p[1] for p in pts]

    def figure(keys, ylabel, title, filename, log):
        fig, axes = plt.subplots(1, len(arrangements), figsize=(6.2 * len(arrangements), 4.4), squeeze=False)
        for ax, arrangement in zip(axes[0], arrangements):
            for kernel in kernels:
                for key, style, label in keys:
                    x, y = series(arrangement, kernel, key)
                    if x:
                        ax.plot(x, y, style, color=colours[kernel], label=label.format(kernel=kernel))
            ax.set_xlabel("particles per side, np")
            ax.set_xticks(sorted({r["np"] for r in rows}))
            ax.set_ylabel(ylabel)
            ax.set_title(names.get(arrangement, arrangement), fontsize=10)
            if log:
                ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
        fig.suptitle(title)
        path = out_dir / filename
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=120, bbox_inches="tight")
        plt.close(fig)
        return path

    steady = all(r.get("t_steady") is not None for r in rows)
    when = "at steady state" if steady else "at the end of each run (not all steady: transient series)"
    return [
        figure([("max_abs_error", "o-", "{kernel}"),
                ("max_abs_error_interior", "s--", "{kernel}, interior")],
               "max |T_SPH - T_series| (°C)",
               f"Plate: maximum error {when} against the Fourier series (paper Fig. 7)",
               "error_vs_np.png", log=True),
        figure([("stepping_s", "o-", "{kernel}")], "solver time (s)",
               "Plate: computing time to steady state (paper Fig. 8)", "cpu_time_vs_np.png", log=False),
    ]


def _snapshot_check(kernel: str, arrangement: str, n: int, baseline: dict[str, Any], out_dir: Path,
                    overrides: dict[str, Any]) -> dict[str, Any]:
    """Repeat one run with the plate's default snapshot interval: what the snapshots cost."""
    from .cases.plate import CASE as PLATE

    every = PLATE.schema["output.every"].default
    row = _run_one(kernel, arrangement, n, out_dir, {**overrides, "output.every": every})
    check = {"kernel": kernel, "virtual": arrangement, "np": n, "output_every_default": every,
             "snapshots_default": row.get("snapshots"), "wall_s_default": row.get("wall_s"),
             "stepping_s_default": row.get("stepping_s"),
             "snapshots_study": baseline.get("snapshots"), "wall_s_study": baseline.get("wall_s"),
             "stepping_s_study": baseline.get("stepping_s")}
    extra = (row.get("snapshots") or 0) - (baseline.get("snapshots") or 0)
    if extra > 0 and row.get("wall_s") is not None and baseline.get("wall_s") is not None:
        check["s_per_snapshot_from_runs"] = (row["wall_s"] - baseline["wall_s"]) / extra
    # the two runs' difference is within the timing noise of a shared machine: time one write too
    from .io.snapshots import write_snapshot
    particles = load_case("plate", overrides={"geometry.np": n, "boundary.virtual": arrangement}).particles
    times = []
    for k in range(5):
        t0 = time.perf_counter()
        write_snapshot(out_dir / "write-test", k, 0.0, 0, particles)
        times.append(time.perf_counter() - t0)
    check["s_per_snapshot_write"] = sorted(times)[len(times) // 2]
    return check


def plate_study(out_dir: str | Path | None = None, quick: bool = False,
                kernels: Iterable[str] | None = None, nps: Iterable[int] | None = None,
                arrangements: Iterable[str] = ARRANGEMENTS, *, overrides: dict[str, Any] | None = None,
                snapshot_check: bool = True, log: Callable[[str], None] = print, client=None,
                workers: int | None = None) -> list[dict[str, Any]]:
    """The paper's plate study (Figures 7 and 8): every kernel x np x arrangement to steady state.

    ``kernels`` default to all five (``quick``: cubic and quintic spline), ``nps`` to the paper's
    50 to 90 (``quick``: 20 and 30), ``arrangements`` to both (``"contour"``, the paper's, and
    ``"layered"``). ``overrides`` are further case keys for every run (e.g. ``{"steady.tol": 0.05}``).
    ``snapshot_check`` repeats the first run with the plate's default snapshot interval and
    reports what the snapshots cost. The runs go to a Dask cluster, as a sweep's do
    (:func:`sphlab.sweeps.dask_client`: ``client``, else a LocalCluster of ``workers`` single-core
    processes, default one per core); each run's times are its own worker's. Writes ``study.csv``, ``study.json`` and the two figures
    into ``out_dir`` (default ``runs/study-plate-<timestamp>``); prints a table; returns the rows
    (dicts with the keys of :data:`COLUMNS`, plus ``run_dir``).
    """
    kernels = tuple(kernels) if kernels is not None else (QUICK_KERNELS if quick else KERNEL_NAMES)
    nps = tuple(int(n) for n in nps) if nps is not None else (QUICK_NPS if quick else PAPER_NPS)
    arrangements = tuple(arrangements)
    overrides = {"time.dt": PAPER_DT, **(overrides or {})}
    for k in kernels:
        if k not in KERNELS:
            raise ValueError(f"unknown kernel {k!r}; expected one of {', '.join(KERNEL_NAMES)}")
    for a in arrangements:
        if a not in ARRANGEMENTS:
            raise ValueError(f"unknown arrangement {a!r}; expected one of {', '.join(ARRANGEMENTS)}")
    if not (kernels and nps and arrangements):
        raise ValueError("the study needs at least one kernel, one np and one arrangement")
    out_dir = Path(out_dir) if out_dir is not None else default_run_dir("study-plate")
    out_dir.mkdir(parents=True, exist_ok=True)

    mode = "quick" if quick else "full"
    settings = {"output.every": STUDY_OUTPUT_EVERY, "output.plots": False, "output.vtk": False, **overrides}
    probe = load_case("plate", overrides={"geometry.np": nps[0], **overrides}).params
    log(f"plate study ({mode}): np {', '.join(map(str, nps))}; kernels {', '.join(kernels)}; "
        f"virtual particles {', '.join(arrangements)}")
    stop = (f"to steady state (max |dT/dt| < {probe['steady.tol']:g} °C/s) or t = {probe['time.t_end']:g} s"
            if probe["steady.tol"] > 0 else f"to t = {probe['time.t_end']:g} s")
    log(f"  each run {stop}, dt = {probe['time.dt']}, snapshots only at the start and the end")
    if quick:
        log(f"  quick: coarse resolutions and {len(kernels)} kernel(s); the paper's study is np "
            f"{', '.join(map(str, PAPER_NPS))} with all five kernels")
    log(f"  output: {out_dir}")
    rows: list[dict[str, Any]] = []
    info: dict[str, Any] = {"study": "plate", "mode": mode, "kernels": list(kernels), "nps": list(nps),
                            "arrangements": list(arrangements), "settings": settings,
                            "stop": stop, "columns": list(COLUMNS), "rows": rows}
    from distributed import as_completed
    plan = [(arrangement, kernel, n) for arrangement in arrangements for kernel in kernels for n in nps]
    with dask_client(client, workers=workers) as client:
        info["workers"] = len(client.scheduler_info().get("workers", {}))
        log(f"  {len(plan)} runs on {info['workers']} Dask worker(s), one core each")
        # every worker loads the kernels before any timed run, as a task (in the worker's one task
        # thread: Numba's compiler is not thread-safe, and client.run would run beside a task)
        client.gather([client.submit(_warm_up_all, list(kernels), workers=[w], allow_other_workers=False,
                                     pure=False, priority=2) for w in client.scheduler_info()["workers"]])
        futures = {client.submit(_run_one, kernel, arrangement, n, str(out_dir / "runs" / f"{arrangement}-{kernel}-np{n}"),
                                 overrides, pure=False): (arrangement, kernel, n) for arrangement, kernel, n in plan}
        done: dict[tuple, dict[str, Any]] = {}
        for future in as_completed(futures):
            arrangement, kernel, n = futures[future]
            row = future.result()
            row["run_dir"] = str(out_dir / "runs" / f"{arrangement}-{kernel}-np{n}")
            done[futures[future]] = row
            rows[:] = [done[key] for key in plan if key in done]  # in the plan's order
            log(f"  {arrangement:<8} {kernel:<15} np {n:>3}: {_fmt(row.get('steps'), 'd')} steps, "
                f"max error {_fmt(row.get('max_abs_error'), '.4g')} °C, "
                f"{_fmt(row.get('wall_s'), '.2f')} s ({row['status']})")
            atomic_write_text(out_dir / "study.csv", _csv_text(rows))
            atomic_write_json(out_dir / "study.json", info)

    if snapshot_check and rows[0].get("wall_s") is not None:
        _warm_up(rows[0]["kernel"])  # this process times the check: its kernels are loaded first
        with tempfile.TemporaryDirectory(prefix="snapshot-check-", dir=out_dir) as tmp:
            check = _snapshot_check(rows[0]["kernel"], rows[0]["virtual"], rows[0]["np"], rows[0],
                                    Path(tmp), overrides)
        info["snapshot_check"] = check
        log(f"  snapshots: writing one takes {check['s_per_snapshot_write'] * 1e3:.1f} ms at np "
            f"{check['np']}; with output.every = {check['output_every_default']:g} s the run wrote "
            f"{check['snapshots_default']} in {_fmt(check['wall_s_default'], '.2f')} s, against "
            f"{check['snapshots_study']} in {_fmt(check['wall_s_study'], '.2f')} s (the study's setting)")

    atomic_write_text(out_dir / "study.csv", _csv_text(rows))
    info["figures"] = [str(p.name) for p in plot_study(rows, out_dir)]
    atomic_write_json(out_dir / "study.json", info)
    log("")
    log(format_table(rows))
    log(f"\nwrote {out_dir / 'study.csv'}, {', '.join(info['figures'])}")
    return rows
