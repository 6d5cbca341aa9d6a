"""The entry point, :func:`sweep` (``sphlab sweep`` and ``sphlab.sweep``): the combinations
checked, the cluster made or connected to, the runs submitted and collected, the table, plots
and report written; Ctrl-C ends it with KeyboardInterrupt once the running runs have stopped.
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path
from typing import Any, Callable

from ..config import CaseError
from .cluster import check_shared_folder, dashboard, dask_client
from .collect import _run_all
from .report import write_outputs
from .runs import RUNS_DIR, combinations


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
