"""``RUN_DIR/report.html``: one self-contained page per run.

It holds the case and its settings (``case.toml``), the metrics with the reference values, the
tolerances and pass/fail (the limits in the case's folder, ``cases/<name>/acceptance.py``), every figure of
``plots/`` (embedded as base64 data URIs, so the page can be mailed or moved on its own) and the
animation. It is written atomically at the end of every run and by ``sphlab report DIR``.

The small HTML helpers here (:func:`page`, :func:`table`, :func:`image`) are shared with the
``sphlab reproduce`` report.
"""

from __future__ import annotations

import base64
import html
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterable

from .._version import __version__
from ..io.atomic import atomic_write_text
from .presentation import presentation

REPORT_NAME = "report.html"
EMBED_LIMIT = 25 * 1024 * 1024  # bytes: a larger animation is linked, not embedded

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;max-width:1200px;
padding:1.5em;color:#1d2330;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em}h2{border-bottom:1px solid #d5d9e0;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}
th,td{border:1px solid #d5d9e0;padding:.3em .6em;text-align:left;vertical-align:top}
th{background:#f1f3f6}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.pass{color:#116b2b;font-weight:600}.fail{color:#b3161b;font-weight:600}
.verdict{display:inline-block;padding:.2em .7em;border-radius:.3em;color:#fff;font-weight:600}
.verdict.pass{background:#1f8a3c}.verdict.fail{background:#c4262b}.verdict.none{background:#6b7280}
figure{margin:1em 0}figure img,figure video{max-width:100%;border:1px solid #e3e6eb}
figcaption{font-size:.9em;color:#4a5262}pre{background:#f6f7f9;padding:.8em;overflow-x:auto;font-size:.85em}
.note{background:#fff7e0;border-left:4px solid #e0a800;padding:.5em .8em}
.muted{color:#6b7280;font-size:.9em}
"""


# -- HTML helpers ------------------------------------------------------------------------------
def esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def fmt(value: Any) -> str:
    """A metric value as text: floats to 4 significant digits, lists shortened."""
    if isinstance(value, bool) or value is None:
        return "—" if value is None else str(value).lower()
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    if isinstance(value, dict):
        return ", ".join(f"{k} {fmt(v)}" for k, v in value.items())
    return str(value)


def table(headers: Iterable[str], rows: Iterable[Iterable[Any]], numeric: Iterable[int] = (),
          raw: bool = False) -> str:
    """An HTML table; cells are escaped unless ``raw`` (then they are HTML already)."""
    numeric = set(numeric)
    out = ["<table><thead><tr>", *(f"<th>{esc(h)}</th>" for h in headers), "</tr></thead><tbody>"]
    for row in rows:
        out.append("<tr>")
        for k, cell in enumerate(row):
            cls = ' class="num"' if k in numeric else ""
            out.append(f"<td{cls}>{cell if raw else esc(cell)}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def image(path: Path, label: str, caption: str = "") -> str:
    """A figure with the PNG/GIF embedded; ``label`` (e.g. ``plots/fields.png``) names the file."""
    mime = "image/gif" if Path(path).suffix == ".gif" else "image/png"
    text = f"<code>{esc(label)}</code>" + (f": {esc(caption)}" if caption else "")
    return (f'<figure><img src="{data_uri(path, mime)}" alt="{esc(label)}" data-file="{esc(label)}">'
            f"<figcaption>{text}</figcaption></figure>")


def video(path: Path, label: str) -> str:
    """The animation: GIF as an image, MP4 as a video; embedded when small enough, else linked."""
    size = path.stat().st_size
    caption = "animation of the run, one frame per saved snapshot (simulated time in each frame)"
    if path.suffix == ".gif":
        if size <= EMBED_LIMIT:
            return image(path, label, caption)
        return f'<figure><img src="{esc(label)}" alt="{esc(label)}"><figcaption><code>{esc(label)}</code>: {caption}</figcaption></figure>'
    src = data_uri(path, "video/mp4") if size <= EMBED_LIMIT else esc(label)
    return (f'<figure><video controls loop muted playsinline src="{src}" data-file="{esc(label)}"></video>'
            f"<figcaption><code>{esc(label)}</code>: {caption}</figcaption></figure>")


def page(title: str, body: str) -> str:
    stamp = time.strftime("%Y-%m-%d %H:%M")
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{esc(title)}</title><style>{CSS}</style></head><body>\n{body}\n"
            f'<p class="muted">Written by sphlab {esc(__version__)} on {stamp}.</p></body></html>\n')


def checks_table(checks) -> str:
    """The acceptance checks of a run (:mod:`sphlab.post.acceptance`) as an HTML table."""
    rows = []
    for c in checks:
        verdict = '<span class="pass">pass</span>' if c.passed else '<span class="fail">FAIL</span>'
        rows.append([esc(c.metric), esc(c.value_text()),
                     esc(c.reference), esc(c.tolerance_text()), verdict])
    return table(["metric", "sphlab", "reference", "tolerance", "result"], rows, numeric=(1,), raw=True)


def verdict_badge(checks) -> str:
    if not checks:
        return '<span class="verdict none">no acceptance criteria</span>'
    ok = all(c.passed for c in checks)
    return f'<span class="verdict {"pass" if ok else "fail"}">{"all checks pass" if ok else "outside tolerance"}</span>'


# -- the run report ----------------------------------------------------------------------------
def figure_files(run_dir: Path, own: dict[str, str]) -> list[Path]:
    """``plots/*.png`` of a run: the case's own figures (the names in ``own``) first, then the
    others (e.g. field_*)."""
    files = sorted((Path(run_dir) / "plots").glob("*.png"))
    return sorted(files, key=lambda p: (p.name not in own, p.name))


def render(run_dir: str | Path) -> str:
    """The HTML text of a run's report."""
    from ..io.run_folder import animation_path, load_run
    from .acceptance import check_summary

    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    case = params.get("case", summary.get("case", "?"))
    checks = check_summary(params, summary) if summary else []
    metrics = summary.get("metrics") or {}
    checked = {c.metric for c in checks}
    parts = [f"<h1>sphlab run: {esc(case)}</h1>",
             f'<p class="muted">run folder <code>{esc(run_dir.resolve().name)}</code></p>']

    status = summary.get("status", "no summary.json: the run did not finish")
    counts = summary.get("particles", {})
    facts = [
        ("status", status),
        ("simulated time", f"{fmt(summary.get('t_end'))} s in {summary.get('steps', '—')} steps"),
        ("wall time", f"{fmt(summary.get('wall_s'))} s (time stepping {fmt(summary.get('stepping_s'))} s)"),
        ("particles", ", ".join(f"{k} {v}" for k, v in counts.items()) or "—"),
        ("time step", fmt(summary.get("dt")) + " s"),
        ("sphlab", summary.get("sphlab_version", "—")),
    ]
    parts.append(f"<p>{verdict_badge(checks)}</p>")
    parts.append(table(["", ""], facts))
    if summary.get("warnings"):
        parts.append('<div class="note"><b>Warnings</b><ul>' +
                     "".join(f"<li>{esc(w)}</li>" for w in summary["warnings"]) + "</ul></div>")

    parts.append("<h2>Validation</h2>")
    if checks:
        parts.append(f"<p>The acceptance criteria of this case (<code>cases/{esc(case)}/acceptance.py</code>); "
                     "<code>sphlab validate</code> runs them at the reference settings.</p>")
        parts.append(checks_table(checks))
    else:
        parts.append("<p>This case has no acceptance criteria.</p>")

    parts.append("<h2>Metrics</h2>")
    rows = [(k + (" *" if k in checked else ""), fmt(v)) for k, v in metrics.items()]
    parts.append(table(["metric (* checked above)", "value"], rows, numeric=(1,)) if rows else "<p>none</p>")
    info = summary.get("info") or {}
    if info:
        parts.append("<h3>Derived set-up numbers</h3>")
        parts.append(table(["quantity", "value"], [(k, fmt(v)) for k, v in info.items()], numeric=(1,)))

    captions = presentation(case).captions
    figures = figure_files(run_dir, captions)
    parts.append("<h2>Figures</h2>")
    if figures:
        for f in figures:
            parts.append(image(f, f"plots/{f.name}", captions.get(f.name, "")))
    else:
        parts.append("<p>No figures (the run had <code>output.plots = false</code>; "
                     "<code>sphlab plot DIR</code> draws them).</p>")
    anim = animation_path(run_dir)
    if anim is not None:
        parts.append("<h2>Animation</h2>")
        parts.append(video(anim, f"plots/{anim.name}"))

    probes = sorted((run_dir / "probes").glob("*.csv"))
    if probes:
        parts.append("<h2>Probes</h2><ul>" + "".join(
            f'<li><a href="probes/{esc(p.name)}"><code>probes/{esc(p.name)}</code></a></li>' for p in probes) + "</ul>")

    parts.append("<h2>Case and settings</h2>")
    parts.append("<p>The fully resolved case: <code>sphlab run case.toml</code> in the run folder repeats the run.</p>")
    toml_text = (run_dir / "case.toml").read_text(encoding="utf-8")
    parts.append(f"<pre>{esc(toml_text)}</pre>")
    return page(f"sphlab {case} run report", "\n".join(parts))


def write_report(run_dir: str | Path) -> Path:
    """Write ``RUN_DIR/report.html`` atomically; return its path."""
    run_dir = Path(run_dir)
    return atomic_write_text(run_dir / REPORT_NAME, render(run_dir))


STRICT_ENV = "SPHLAB_STRICT_OUTPUTS"
"""Environment variable: when set (to anything but "" or "0"), a failure to write the animation
or the report raises instead of becoming a warning (the test suite sets it)."""


def strict() -> bool:
    """Whether failures of the run's outputs raise (:data:`STRICT_ENV`)."""
    return os.environ.get(STRICT_ENV, "") not in ("", "0")


def animated(run_dir: str | Path) -> bool:
    """Whether the run's case moves (its end of run writes an animation)."""
    try:
        case = json.loads((Path(run_dir) / "summary.json").read_text()).get("case")
    except (OSError, ValueError):
        case = None
    return presentation(case or "").animated


def write_animation(run_dir: str | Path, recorded=None) -> Path:
    """The run's animation, from the frames ``recorded`` during the run where it holds them all
    (see :func:`sphlab.post.animation.animate`)."""
    from .animation import animate
    return animate(Path(run_dir), recorded=recorded)


def after_run(run_dir: str | Path, *, figures: bool = True, log: Callable[[str], None] | None = None,
              recorded=None, animation: tuple[bool, Any] | None = None) -> None:
    """End-of-run outputs: the animation (cases that move, when figures are drawn,
    :func:`write_animation`) and the report. ``animation``: the outcome (ok, the path or the
    exception) of the animation where it was made beforehand, beside the figures
    (:func:`sphlab.io.background.side_by_side`).

    Called by the simulation after the figures; a failure here is a warning, never a failed run
    (unless the environment variable :data:`STRICT_ENV` is set: then it raises).
    """
    log = log or (lambda msg: print(msg, file=sys.stderr))
    run_dir = Path(run_dir)
    if animation is None and figures and animated(run_dir):
        try:
            animation = (True, write_animation(run_dir, recorded))
        except Exception as exc:
            animation = (False, exc)
    if animation is not None and not animation[0]:  # a missing animation must not fail a finished run
        exc = animation[1]
        if strict():
            raise exc
        log(f"warning: the animation was not written: {exc.__class__.__name__}: {exc}")
    try:
        write_report(run_dir)
    except Exception as exc:
        if strict():
            raise
        log(f"warning: {REPORT_NAME} was not written: {exc.__class__.__name__}: {exc}")
