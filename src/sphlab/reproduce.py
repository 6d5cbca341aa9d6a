"""``sphlab reproduce``: the paper's three test cases rerun, its results beside sphlab's, one HTML page.

* Plate (paper 4.1, Figures 7 and 8): every kernel x np in {50, 60, 70, 80, 90} to steady state,
  maximum error against the Fourier series and computing time (:func:`sphlab.study.plate_study`).
* Tank (paper 4.2): the modified and the standard pressure form, cubic and quintic spline,
  against the exact hydrostatic pressure, with the acceptance checks of :mod:`sphlab.validate`.
* Dam break (paper 4.3): the paper preset for both columns (height 0.114 m and 0.228 m) with
  alpha = 0.2 and 0.3, and the default preset; the paper's Table III: the surge front at t = 0.1
  and 0.2 s, the paper's x_exp and x_SPH (:mod:`sphlab.reference.paper`), Martin & Moyce (1952)
  at the same times, sphlab's x, and the percentage difference of the paper's eq. (21),
  (x_exp - x) / x_exp * 100; printed, and on the page.

``quick=True`` uses coarse resolutions and short times (stated in the report, see
:data:`QUICK`); ``sections`` runs a part, ``overrides`` sets case keys in every tank and
dam-break run. Output: ``OUT/reproduce.html`` (self-contained),
``OUT/reproduce.json`` (every number in it) and the run folders below ``OUT``.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .io.atomic import atomic_path, atomic_write_json, atomic_write_text
from .reference.paper import CITATION as PAPER_CITATION
from .post.report import checks_table, esc, fmt, image, page, table, verdict_badge
from .sweeps import dask_client, task_threads

TANK_RUNS = [(form, kernel) for form in ("modified", "standard") for kernel in ("cubic_spline", "quintic_spline")]
DAMBREAK_HEIGHTS = (0.114, 0.228)  # m: the paper's two columns (n^2 = 1 and 2), width 0.114 m
DAMBREAK_ALPHAS = (0.2, 0.3)
TABLE_TIMES = (0.1, 0.2)  # s: the times of the paper's Table III

FULL = {
    "plate": "np = 50, 60, 70, 80, 90 with all five kernels, both virtual-particle arrangements, to steady state",
    "tank": {"geometry.np": 50, "time.t_end": 5.0},
    "dambreak": {"time.t_end": 0.3},
}
QUICK = {
    "plate": "np = 20 and 30 with the cubic and the quintic spline (the quick plate study)",
    "tank": {"geometry.np": 20, "time.t_end": 0.5},
    "dambreak": {"time.t_end": 0.2, "geometry.dx": 0.00489},
}
"""What ``--quick`` changes (the full settings are :data:`FULL` and the cases' defaults)."""

PAPER_WIDTH = 0.114  # m: the column width of the paper's dam break
SECTIONS = ("plate", "tank", "dambreak")


def _paper_table3() -> dict[tuple[int, float, float], dict[str, float]]:
    """The paper's Table 3 (:func:`sphlab.reference.paper.table3`) by (n^2, alpha, t)."""
    from .reference.paper import table3
    return {(r["n2"], round(r["alpha"], 6), round(r["t_s"], 6)): r for r in table3()}


def _paper_x_exp() -> dict[tuple[int, float], dict[str, float]]:
    """The paper's x_exp (cm) by (n^2, t), with Martin & Moyce's front at the same t (cm): their
    a = 2.25 in curve Froude-scaled to a = 0.114 m (T = n t sqrt(g/a), linear interpolation)."""
    from .reference import martin_moyce
    out = {}
    for (n2, _alpha, t), r in _paper_table3().items():
        T, Z = martin_moyce.surge_front(n2)
        T_t = float(martin_moyce.front_time(t, width=PAPER_WIDTH, n2=n2))
        out[(n2, t)] = {"x_exp_cm": r["x_exp_cm"], "x_mm_cm": 100.0 * PAPER_WIDTH * float(np.interp(T_t, T, Z))}
    return out


def _run(case: str, settings: dict[str, Any], out: Path) -> dict[str, Any]:
    """Run one case (on a worker); return the summary (or the failure), the checks and the CPU time."""
    from .cases import load_case
    from .runner import run
    from .simulation import Diverged
    from .validate import check_summary

    task_threads()
    c = load_case(case, overrides={"output.vtk": False, **settings})
    cpu0, wall0 = time.process_time(), time.perf_counter()
    try:
        summary = run(c, out, progress=False).summary
    except Diverged as exc:
        summary = {"case": case, "status": "diverged", "metrics": {}, "info": c.info, "message": str(exc)}
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    checks = check_summary({"case": case, **c.params}, summary)
    return {"settings": settings, "params": c.params, "summary": summary, "checks": checks, "cpu_s": cpu,
            "wall_s": wall, "run_dir": out}


def _run_all(client, jobs: list[tuple[str, dict[str, Any], Path]], log: Callable[[str], None]) -> list[dict[str, Any]]:
    """The runs ``jobs`` ((case, settings, folder) each) on the Dask cluster of ``client``, all at
    once; their results in the jobs' order (each logged as it ends)."""
    from distributed import as_completed
    # priority 1: before the plate study's many short runs (priority 0), the longest first
    futures = {client.submit(_run, case, settings, out, pure=False, priority=1): k
               for k, (case, settings, out) in enumerate(jobs)}
    results: dict[int, dict[str, Any]] = {}
    for future in as_completed(futures):
        r = results[futures[future]] = future.result()
        log(f"  {r['summary'].get('case')} {Path(r['run_dir']).name}: {r['summary'].get('status')}, {r['wall_s']:.1f} s")
    return [results[k] for k in range(len(jobs))]


# -- plate ---------------------------------------------------------------------------------------
def plate_section(out: Path, quick: bool, log: Callable[[str], None], client) -> dict[str, Any]:
    """The plate study: the rows of :func:`sphlab.study.plate_study` and its figures."""
    from .study import plate_study
    rows = plate_study(out, quick=quick, log=lambda msg: log("  " + msg) if msg else None, snapshot_check=False,
                       client=client)
    figures = [out / n for n in ("error_vs_np.png", "cpu_time_vs_np.png") if (out / n).is_file()]
    return {"rows": rows, "figures": figures}


# -- tank ----------------------------------------------------------------------------------------
def tank_section(out: Path, quick: bool, log: Callable[[str], None], client,
                 overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    base = {**(QUICK["tank"] if quick else FULL["tank"]), **(overrides or {})}
    jobs = [("tank", {**base, "physics.pressure_form": form, "physics.kernel": kernel, **(overrides or {})},
             out / f"{form}-{kernel}") for form, kernel in TANK_RUNS]
    return {"runs": _run_all(client, jobs, log)}


# -- dam break -----------------------------------------------------------------------------------
def _front_at(run: dict[str, Any], t: float) -> float | None:
    """The surge front x (cm) of a run at time t, from its probe file (None if it stopped before t)."""
    from .io.run_folder import read_probe
    front_file = Path(run["run_dir"]) / "probes" / "front.csv"
    if not front_file.is_file():
        return None
    front = read_probe(front_file)
    if not len(front["t"]) or front["t"][-1] < t - 1e-9:
        return None
    return 100.0 * float(np.interp(t, front["t"], front["x"]))


def dambreak_section(out: Path, quick: bool, log: Callable[[str], None], client,
                     overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The paper preset for both columns at both alphas, and the default (modern) preset for both
    columns; Table III: x_exp, Martin & Moyce, the paper's x_SPH and sphlab's x with the paper's
    eq. (21) percentage difference (x_exp - x) / x_exp * 100."""
    from .reference.paper import percentage_difference
    base = QUICK["dambreak"] if quick else FULL["dambreak"]
    paper, exp = _paper_table3(), _paper_x_exp()
    runs, rows, jobs = [], [], []
    plan = [("paper", height, alpha) for height in DAMBREAK_HEIGHTS for alpha in DAMBREAK_ALPHAS]
    plan += [("modern", height, None) for height in DAMBREAK_HEIGHTS]
    for preset, height, alpha in plan:
        settings = {"preset": preset, "geometry.column_height": height, **base}
        if alpha is not None:
            settings["physics.artificial_viscosity.alpha"] = alpha
        settings.update(overrides or {})
        name = f"h{height:g}-alpha{alpha:g}" if preset == "paper" else f"h{height:g}-{preset}"
        jobs.append(("dambreak", settings, out / name))
    for (preset, height, alpha), r in zip(plan, _run_all(client, jobs, log)):
        r["height"], r["preset"] = height, preset
        r["alpha"] = r["params"]["physics.artificial_viscosity.alpha"]
        runs.append(r)
        n2 = 1 if height / PAPER_WIDTH < 1.5 else 2
        for t in TABLE_TIMES:
            x = _front_at(r, t)
            ref = exp.get((n2, round(t, 6)), {})
            x_exp, x_mm = ref.get("x_exp_cm"), ref.get("x_mm_cm")
            p = paper.get((n2, round(r["alpha"], 6), round(t, 6)), {}) if preset == "paper" else {}
            x_paper = p.get("x_sph_cm")
            rows.append({
                "preset": preset, "column_height_m": height, "n2": n2, "alpha": r["alpha"], "t_s": t,
                "x_exp_cm": x_exp, "x_martin_moyce_cm": x_mm,
                "x_sph_paper_cm": x_paper, "dx_p_paper_percent": p.get("dx_p_percent"),
                "x_sphlab_cm": x,
                "dx_p_sphlab_percent": None if x is None or not x_exp else float(percentage_difference(x_exp, x)),
                "sphlab_minus_paper_sph_cm": None if x is None or x_paper is None else x - x_paper,
                "sphlab_minus_martin_moyce_cm": None if x is None or x_mm is None else x - x_mm,
            })
    figure = _front_figure(runs, out / "front_comparison.png")
    closeness = _closeness(rows)
    text = table3_text(rows, closeness)
    log(text)
    return {"runs": runs, "table": rows, "closeness": closeness, "table_text": text,
            "figures": [figure] if figure else []}


def _closeness(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """How close the paper preset comes to the paper's own x_SPH: over the rows of Table III with
    both values, the mean and the largest |x_sphlab - x_SPH| (cm) and the same relative to x_SPH."""
    d = [(r["x_sphlab_cm"], r["x_sph_paper_cm"]) for r in rows
         if r["preset"] == "paper" and r["x_sphlab_cm"] is not None and r["x_sph_paper_cm"] is not None]
    if not d:
        return {"rows": 0}
    diff = np.array([abs(x - p) for x, p in d])
    rel = np.array([abs(x - p) / p for x, p in d])
    return {"rows": len(d), "mean_abs_cm": float(diff.mean()), "max_abs_cm": float(diff.max()),
            "mean_rel": float(rel.mean()), "max_rel": float(rel.max())}


TABLE3_COLUMNS = ("column (m)", "t (s)", "x_exp (cm)", "M&M (cm)",
                  "x_SPH(0.2)", "dx_p x_SPH(0.2)", "sphlab(0.2)", "dx_p sphlab(0.2)",
                  "x_SPH(0.3)", "dx_p x_SPH(0.3)", "sphlab(0.3)", "dx_p sphlab(0.3)",
                  "default", "dx_p default")
"""Columns of Table III (text and HTML): the paper's x_SPH and its printed Delta x_p, sphlab's x
with the paper preset and its Delta x_p, for alpha = 0.2 and 0.3; then the default preset."""


def table3_rows(rows: list[dict[str, Any]]) -> list[list[str]]:
    """Table III, one line per column and time, cells as text (Delta x_p in %, eq. 21's sign)."""
    out = []
    for height in DAMBREAK_HEIGHTS:
        for t in TABLE_TIMES:
            sel = [r for r in rows if r["column_height_m"] == height and r["t_s"] == t]
            if not sel:
                continue
            first = sel[0]
            line = [_num(height, "g"), _num(t, "g"), _num(first["x_exp_cm"], ".2f"), _num(first["x_martin_moyce_cm"], ".2f")]
            for alpha in DAMBREAK_ALPHAS:
                r = next((r for r in sel if r["preset"] == "paper" and r["alpha"] == alpha), None)
                if r is None:
                    line += ["—"] * 4
                    continue
                line += [_num(r["x_sph_paper_cm"], ".2f"), _num(r["dx_p_paper_percent"], "+.2f"),
                         _num(r["x_sphlab_cm"], ".2f"), _num(r["dx_p_sphlab_percent"], "+.2f")]
            r = next((r for r in sel if r["preset"] == "modern"), None)
            line += ["—", "—"] if r is None else [_num(r["x_sphlab_cm"], ".2f"), _num(r["dx_p_sphlab_percent"], "+.2f")]
            out.append(line)
    return out


def _closeness_sentence(c: dict[str, Any]) -> str:
    if not c.get("rows"):
        return "No row has both sphlab's paper preset and the paper's x_SPH."
    return (f"sphlab's paper preset against the paper's own x_SPH, over {c['rows']} entries: "
            f"|x_sphlab - x_SPH| = {c['mean_abs_cm']:.2f} cm on average, at most {c['max_abs_cm']:.2f} cm "
            f"({100 * c['mean_rel']:.1f} % and {100 * c['max_rel']:.1f} % of x_SPH).")


def table3_text(rows: list[dict[str, Any]], closeness: dict[str, Any]) -> str:
    """Table III as plain text (what ``sphlab reproduce`` prints)."""
    body = table3_rows(rows)
    cols = list(TABLE3_COLUMNS)
    widths = [max(len(c), *(len(line[i]) for line in body)) if body else len(c) for i, c in enumerate(cols)]
    fmt_line = lambda cells: "  ".join(c.rjust(w) for c, w in zip(cells, widths))  # noqa: E731
    lines = ["Table III: surge front x (cm, from the back wall), column 0.114 m wide; "
             "dx_p = (x_exp - x) / x_exp * 100 (%), the paper's eq. (21)",
             fmt_line(cols), fmt_line(["-" * w for w in widths])]
    lines += [fmt_line(line) for line in body]
    lines.append("(0.2), (0.3): alpha; x_exp, x_SPH and dx_p x_SPH: the paper's Table 3; M&M: Martin & Moyce (1952) "
                 "at the same t (T = n t sqrt(g/a)); sphlab: preset \"paper\"; default: preset \"modern\" "
                 "(alpha = 0.1).")
    lines.append(_closeness_sentence(closeness))
    return "\n".join(lines)


def _front_figure(runs: list[dict[str, Any]], path: Path) -> Path | None:
    """Surge front Z(T) of every dam-break run, Martin & Moyce and the paper's x_exp, per column."""
    import matplotlib.pyplot as plt

    from .io.run_folder import read_probe
    from .reference import martin_moyce

    paper = _paper_x_exp()
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), layout="constrained")
    for ax, height in zip(axes, DAMBREAK_HEIGHTS):
        n2 = 1 if height / 0.114 < 1.5 else 2
        T, Z = martin_moyce.surge_front(n2)
        ax.plot(T, Z, "ko", mfc="none", label=f"Martin & Moyce (1952), n² = {n2}")
        for k, r in enumerate(x for x in runs if x["height"] == height):
            f = Path(r["run_dir"]) / "probes" / "front.csv"
            if not f.is_file():
                continue
            front = read_probe(f)
            info = r["summary"].get("info", {})
            a = info.get("column_width", 0.114)
            n2_sim = info.get("n2", n2)
            ax.plot(martin_moyce.front_time(front["t"], width=a, n2=n2_sim), front["x"] / a, f"C{k}-",
                    label=f"sphlab, preset {r.get('preset', 'paper')}, α = {r['alpha']:g}")
        a = 0.114
        for t in TABLE_TIMES:
            ref = paper.get((n2, round(t, 6)))
            if ref:
                ax.plot(martin_moyce.front_time(t, width=a, n2=n2), ref["x_exp_cm"] / 100 / a, "r^", ms=8,
                        label="paper's x_exp" if t == TABLE_TIMES[0] else None)
        ax.set_xlabel("T = n t √(g/a)")
        ax.set_ylabel("Z = x / a")
        ax.set_title(f"column {height:g} m high, 0.114 m wide (n² = {n2})")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("dam break, paper preset: surge front")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


# -- the page ------------------------------------------------------------------------------------
def _rel(path: Path, root: Path) -> str:
    try:
        return Path(path).resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return Path(path).as_posix()


def _num(value: Any, spec: str = ".4g") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return format(value, spec)


def render(out: Path, quick: bool, plate: dict | None, tank: dict | None, dambreak: dict | None, wall_s: float,
           sections: tuple[str, ...] | None = None, overrides: dict[str, Any] | None = None) -> str:
    """The HTML page; a section given as None (not run) is left out."""
    mode = "quick" if quick else "full"
    s = QUICK if quick else FULL
    parts = [f"<h1>sphlab reproduces the paper ({mode})</h1>",
             "<p>The paper's three test cases, rerun: heat diffusion in a plate (section 4.1), still water "
             "in a tank (4.2) and the collapse of a water column (4.3). Each run has its own folder and "
             "report below this page.</p>"]
    if quick:
        parts.append('<p class="note"><b>Quick mode</b>: coarse resolutions and short times, so the numbers '
                     "differ from the paper's settings. Plate: " + esc(s["plate"]) + "; tank: " +
                     esc(fmt(s["tank"])) + "; dam break: " + esc(fmt(s["dambreak"])) +
                     ". Run <code>sphlab reproduce</code> without <code>--quick</code> for the paper's settings.</p>")
    parts.append(f"<p>Total time: {wall_s:.0f} s.</p>")
    if sections is not None and set(sections) != set(SECTIONS):
        parts.append("<p>Sections run: " + esc(", ".join(sections)) + ".</p>")
    if overrides:
        parts.append('<p class="note">Set in every tank and dam-break run (<code>--set</code>): '
                     + esc(fmt(overrides)) + ".</p>")

    # plate
    if plate is not None:
        parts += _plate_parts(out, s, plate)
    if tank is not None:
        parts += _tank_parts(out, s, tank)
    if dambreak is not None:
        parts += _dambreak_parts(out, s, dambreak)
    return page(f"sphlab reproduce ({mode})", "\n".join(parts))


def _plate_parts(out: Path, s: dict, plate: dict) -> list[str]:
    parts = []
    parts.append("<h2>Plate: error and computing time against resolution and kernel (paper Figures 7 and 8)</h2>")
    parts.append("<p>Settings: " + esc(s["plate"]) + ". Error: max |T_SPH − T_series| over all real particles "
                 "(and beyond one support radius from the sides: interior) at steady state, against the "
                 "Fourier series summed to convergence (the paper's 90 terms leave up to 3.7 °C of series error "
                 "next to the hot corners at np = 90). CPU time: process CPU time of the run, all threads. The paper gives "
                 "these as curves; its numbers are not in the shipped reference data, so compare the shape with "
                 "its figures.</p>")
    rows = []
    for r in plate["rows"]:
        rows.append([r.get("virtual", ""), r.get("kernel"), r.get("np"), _num(r.get("max_abs_error")),
                     _num(r.get("max_abs_error_interior")), _num(r.get("cpu_s"), ".2f"),
                     _num(r.get("stepping_s"), ".2f"), r.get("steps") or "—", _num(r.get("t_steady"), ".4f"),
                     r.get("status") or ""])
    parts.append(table(["virtual particles", "kernel", "np", "max error (°C)", "interior (°C)", "CPU (s)",
                        "solver wall (s)", "steps", "t steady (s)", "status"], rows, numeric=(2, 3, 4, 5, 6, 7, 8)))
    for f in plate["figures"]:
        parts.append(image(f, _rel(f, out)))
    return parts


def _tank_parts(out: Path, s: dict, tank: dict) -> list[str]:
    parts = []
    parts.append("<h2>Tank: still water against hydrostatics (paper 4.2)</h2>")
    parts.append("<p>Settings: " + esc(fmt(s["tank"])) + ", open tank, dummy wall particles. The modified "
                 "form (paper eqs. 15-18) takes gravity into the pressure, so water at ρ0 feels no force; the "
                 "standard form carries gravity and the Tait pressure and must find its equilibrium. The "
                 "paper's numbers for this case are not in the shipped reference data.</p>")
    rows = []
    for r in tank["runs"]:
        m = r["summary"].get("metrics", {})
        link = _rel(Path(r["run_dir"]) / "report.html", out)
        rows.append([esc(r["settings"]["physics.pressure_form"]), esc(r["settings"]["physics.kernel"]),
                     _num(m.get("pressure_l2_rel_error")), _num(m.get("bottom_pressure_rel_error")),
                     _num(m.get("max_displacement")), _num(m.get("max_speed")), _num(r["cpu_s"], ".1f"),
                     verdict_badge(r["checks"]), f'<a href="{esc(link)}">report</a>'])
    parts.append(table(["pressure form", "kernel", "p L2 rel. error", "bottom p rel. error", "max displacement (m)",
                        "max speed (m/s)", "CPU (s)", "checks", "run"], rows, numeric=(2, 3, 4, 5, 6), raw=True))
    for r in tank["runs"]:
        parts.append(f"<h3>{esc(r['settings']['physics.pressure_form'])} form, {esc(r['settings']['physics.kernel'])}</h3>")
        parts.append(checks_table(r["checks"]))
    for r in tank["runs"]:
        if r["settings"]["physics.kernel"] == "cubic_spline":
            f = Path(r["run_dir"]) / "plots" / "pressure.png"
            if f.is_file():
                parts.append(image(f, _rel(f, out), f"{r['settings']['physics.pressure_form']} form, cubic spline"))
    return parts


def _dambreak_parts(out: Path, s: dict, dambreak: dict) -> list[str]:
    parts = []
    parts.append("<h2>Dam break: surge front against the paper and Martin &amp; Moyce (paper 4.3, Table III)</h2>")
    parts.append("<p>Settings: preset <code>paper</code> (semi-implicit Euler, dt = 1e-5 s, collision walls, CSPM, "
                 "zero pressure on the free surface, B = 0.85e5 Pa; at dx = 3.26 mm the paper's 36 × 36 and 36 × 71 "
                 "particles) at α = 0.2 and 0.3, and the default preset <code>modern</code> (α = 0.1); "
                 "column width 0.114 m, heights 0.114 m and 0.228 m, "
                 + esc(fmt(s["dambreak"])) + ". x: the surge front measured from the left wall. x_exp and x_SPH: "
                 "the experimental front and the paper's own SPH front, from the paper's Table 3 ("
                 + esc(PAPER_CITATION) + "). M&amp;M: Martin &amp; Moyce's a = 2.25 in measurements Froude-scaled to "
                 "a = 0.114 m at the same t (T = n t √(g/a)). Δx_p: the paper's eq. (21), (x_exp − x)/x_exp × 100 "
                 "(positive: the front lags behind x_exp), for the paper's x_SPH as its table prints it and for "
                 "sphlab's x.</p>")
    parts.append(table(TABLE3_COLUMNS, table3_rows(dambreak["table"]), numeric=tuple(range(len(TABLE3_COLUMNS)))))
    parts.append("<p>" + esc(_closeness_sentence(dambreak.get("closeness", {}))) + "</p>")
    rows = []
    for r in dambreak["runs"]:
        m = r["summary"].get("metrics", {})
        link = _rel(Path(r["run_dir"]) / "report.html", out)
        rows.append([_num(r["height"], "g"), esc(r.get("preset", "paper")), _num(r["alpha"], "g"),
                     esc(r["summary"].get("status", "")),
                     _num(m.get("front_rmse_vs_martin_moyce_T2.5")), _num(m.get("front_rmse_vs_martin_moyce")),
                     _num(r["cpu_s"], ".1f"), verdict_badge(r["checks"]), f'<a href="{esc(link)}">report</a>'])
    parts.append("<p>The check is the dam break's acceptance criterion (RMS ΔZ for T ≤ 2.5 below 0.15), "
                 "which <code>sphlab validate</code> applies to the default (modern) preset.</p>")
    parts.append(table(["height (m)", "preset", "α", "status", "RMS ΔZ, T ≤ 2.5", "RMS ΔZ, all", "CPU (s)", "checks",
                        "run"], rows, numeric=(0, 2, 4, 5, 6), raw=True))
    for f in dambreak["figures"]:
        parts.append(image(f, _rel(f, out), "circles: Martin & Moyce (1952); triangles: the paper's x_exp; "
                                            "lines: sphlab"))
    return parts


def reproduce(out: str | Path | None = None, quick: bool = False,
              log: Callable[[str], None] = print, sections: tuple[str, ...] | None = None,
              overrides: dict[str, Any] | None = None, client=None, workers: int | None = None) -> Path:
    """Rerun the paper's cases into ``out`` (default ``runs/reproduce-<timestamp>``) and write
    ``reproduce.html`` there; return its path. ``sections``: a subset of :data:`SECTIONS`
    (default all). ``overrides``: case keys set in every tank and dam-break run, after the
    section's own settings (e.g. a coarser ``geometry.dx``); the page states them. The runs go to
    a Dask cluster (:func:`sphlab.sweeps.dask_client`: ``client``, else a LocalCluster of
    ``workers`` single-core processes, default one per core)."""
    from .simulation import default_run_dir
    from .validate import Check

    sections = SECTIONS if not sections else tuple(x for x in SECTIONS if x in sections)
    out = Path(out) if out is not None else default_run_dir("reproduce")
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    mode = "quick" if quick else "full"
    log(f"sphlab reproduce ({mode}) -> {out}")
    plate = tank = dambreak = None
    # every run on the cluster, as a sweep's; the plate study in a thread of its own, so that its
    # runs fill the cores beside the (longer, first-served) tank and dam-break runs
    with dask_client(client, workers=workers) as client, ThreadPoolExecutor(1) as beside:
        plate_future = beside.submit(plate_section, out / "plate", quick, log, client) if "plate" in sections else None
        if "tank" in sections:
            tank = tank_section(out / "tank", quick, log, client, overrides)
        if "dambreak" in sections:
            dambreak = dambreak_section(out / "dambreak", quick, log, client, overrides)
        plate = plate_future.result() if plate_future is not None else None
    wall = time.perf_counter() - wall0
    path = atomic_write_text(out / "reproduce.html", render(out, quick, plate, tank, dambreak, wall, sections,
                                                                  overrides))

    def plain(run):
        d = {k: v for k, v in run.items() if k not in ("params", "checks")}
        d["checks"] = [c.__dict__ for c in run["checks"] if isinstance(c, Check)]
        return d

    atomic_write_json(out / "reproduce.json", {
        "mode": mode, "wall_s": wall, "quick_settings": QUICK if quick else None, "sections": list(sections),
        "overrides": overrides or {},
        "plate": plate["rows"] if plate else None, "tank": [plain(r) for r in tank["runs"]] if tank else None,
        "dambreak_table": dambreak["table"] if dambreak else None,
        "dambreak_closeness": dambreak["closeness"] if dambreak else None,
        "dambreak": [plain(r) for r in dambreak["runs"]] if dambreak else None})
    log(f"wrote {path} ({wall:.0f} s)")
    return path
