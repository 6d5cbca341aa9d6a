"""The live view of ``sphlab lab``: frames per second and what the page costs the solver.

Alternating, ``--repeat`` times: the default dam break (or ``--case-t-end``) run with

    sphlab run dambreak -o DIR --quiet

and the same case run from the lab's page: a ``sphlab lab`` server process, its page in headless
Chromium (selenium), Run A pressed, the page kept open until the run ends. Reported: the solver
time of both (``stepping_s`` of their summaries) and its ratio, lab / alone; the frames per
second the page received (each redraws the view; the mean from the first frame to the last, as
the page shows it); the frames the run took and the page sent. A screenshot of the running page
is written beside the JSON (``benchmarks/results/lab-<timestamp>.png``). Needs Chromium and
chromedriver (Debian packages) and selenium (``pip install -e ".[test]"``); without them the
section is skipped with a note.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from .common import RESULTS_DIR, log, make_row


def alone(run_dir: Path, t_end: float) -> float:
    cmd = [sys.executable, "-m", "sphlab.cli", "run", "dambreak", "-o", str(run_dir), "--quiet"]
    if t_end:
        cmd += ["--set", f"time.t_end={t_end}"]
    subprocess.run(cmd, check=True, capture_output=True, timeout=1800)
    return json.loads((run_dir / "summary.json").read_text())["stepping_s"]


def in_the_lab(root: Path, t_end: float, screenshot: Path | None) -> dict[str, Any]:
    from sphlab.lab.headless import Lab, Page, headless_chromium, wait_for

    lab = Lab(root)
    driver = headless_chromium(1500, 1100)
    try:
        page = Page(driver, lab.url)
        if t_end:
            page.type("time.t_end", repr(t_end))
        page.click("run-a")
        wait_for(lambda: "drawn" in (page.model("status-A", "text") or ""), 600, "the first frame", 0.2)
        if screenshot is not None:
            time.sleep(1.0)
            driver.save_screenshot(str(screenshot))
        results = wait_for(lambda: page.model("results-A", "text"), 1800, "the end of the run", 0.5)
        frames = next(iter(page.frames().values()))
    finally:
        driver.quit()
        lab.interrupt()
    sent = re.search(r"(\d+) of the run's (\d+) frames", results)
    (run_dir,) = [p for p in root.iterdir() if p.is_dir()]
    summary = json.loads((run_dir / "summary.json").read_text())
    return {"stepping_s": summary["stepping_s"], "fps": frames["mean"], "received": frames["count"],
            "sent": int(sent.group(1)) if sent else None, "taken": int(sent.group(2)) if sent else None}


def run(args) -> tuple[list[dict[str, Any]], list[str]]:
    from sphlab.lab.headless import BrowserMissing, headless_chromium

    try:
        headless_chromium().quit()
    except BrowserMissing as exc:
        return [], [f"lab: skipped: {exc}"]
    t_end = args.case_t_end
    plain, lab, fps, ratios, taken = [], [], [], [], []
    shot = RESULTS_DIR / f"lab-{time.strftime('%Y%m%d-%H%M%S')}.png"
    shot.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="sphlab-bench-lab-") as tmp:
        tmp = Path(tmp)
        alone(tmp / "warm-up", 0.01)  # the kernels loaded once before timing
        for k in range(args.repeat):
            log(f"lab: run {k + 1}/{args.repeat} alone, then from the page")
            plain.append(alone(tmp / f"alone-{k}", t_end))
            result = in_the_lab(tmp / f"lab-{k}", t_end, shot if k == 0 else None)
            lab.append(result["stepping_s"])
            fps.append(result["fps"])
            ratios.append(lab[-1] / plain[-1])
            taken.append(result["taken"] or 0)
    case = f"dambreak{'' if not t_end else f' t_end={t_end}'}"
    rows = [make_row("lab", f"{case}, alone", "solver time", "s", plain),
            make_row("lab", f"{case}, page open", "solver time", "s", lab),
            make_row("lab", f"{case}, page open / alone (pairs)", "ratio", "", ratios),
            make_row("lab", f"{case}, page open", "frames per second drawn", "1/s", fps),
            make_row("lab", f"{case}, page open", "frames taken by the run", "", taken)]
    return rows, [f"lab: a screenshot of the running page: {shot}"]
