"""The sweep's report: ``report.html`` (the results table, each run linked to its own report, and
the figures), and :func:`write_outputs`, which writes the table, the plots and the report.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .results import RESULTS_NAME, numeric_metrics, plot_results, results_csv
from .runs import RUNS_DIR, SweepRun


def report_html(out: Path, rows: list[dict[str, Any]], vary: dict[str, list[Any]], figures: list[Path]) -> str:
    """The sweep page: the table (each run linked to its own report) and the figures."""
    from ..post.report import esc, fmt, image, page, table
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
    from ..io.atomic import atomic_write_text
    atomic_write_text(out / RESULTS_NAME, results_csv(rows, list(vary)))
    figures = plot_results(rows, vary, out / "plots")
    atomic_write_text(out / "report.html", report_html(out, rows, vary, figures))
