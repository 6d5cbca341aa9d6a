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

The package, one room per concept: :mod:`.runs` (the combinations and one run on a worker),
:mod:`.cluster` (the Dask cluster and its client), :mod:`.collect` (submitting the runs and
collecting their rows, Ctrl-C), :mod:`.results` (the table and its plots), :mod:`.report` (the
sweep's page and outputs) and :mod:`.entry` (:func:`sweep`).
"""

from __future__ import annotations

from .cluster import WORKER_ENV, check_shared_folder, dashboard, dask_client, default_workers, local_client
from .collect import STOP_EVENT, STOP_WAIT_S, running_text, simulated_time
from .entry import sweep
from .report import report_html, write_outputs
from .results import FIXED_COLUMNS, RESULTS_NAME, numeric_metrics, plot_results, read_results, results_csv
from .runs import RUNS_DIR, SweepRun, combinations, parse_vary, run_name, run_one, task_threads

__all__ = ["FIXED_COLUMNS", "RESULTS_NAME", "RUNS_DIR", "STOP_EVENT", "STOP_WAIT_S", "WORKER_ENV", "SweepRun",
           "check_shared_folder", "combinations", "dashboard", "dask_client", "default_workers", "local_client",
           "numeric_metrics", "parse_vary", "plot_results", "read_results", "report_html", "results_csv",
           "run_name", "run_one", "running_text", "simulated_time", "sweep", "task_threads", "write_outputs"]
