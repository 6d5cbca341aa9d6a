"""``sphlab sweep`` on a real Dask LocalCluster (worker processes, nothing mocked).

The runs are small plates (8-10 particles a side, a few steps) and a tiny dam break: the sweep's
machinery is what is tested; the physics of each run is the ordinary run's, checked bit for bit
against ``sphlab run`` with the same values.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from sphlab.sweeps import SweepRun, numeric_metrics, read_results, running_text  # noqa: E402
from test_robustness import assert_same_run, run_cli  # noqa: E402

PLATE = ["--set", "time.t_end=0.01", "--set", "output.plots=false"]


def rows_of(out: Path) -> dict[str, dict]:
    with open(out / "results.csv", newline="") as f:
        return {r["run"]: r for r in csv.DictReader(f)}


def test_four_plates_on_two_workers_match_plain_runs(tmp_path, capsys):
    out = tmp_path / "sweep"
    code, stdout, stderr = run_cli(["sweep", "plate", "--vary", "geometry.np=8,10", "--vary",
                                    "physics.kernel=cubic_spline,quintic_spline", *PLATE, "-o", out,
                                    "--workers", "2", "--quiet"], capsys)
    assert code == 0, stderr
    assert "Dask workers" in stderr and "4 of 4 runs ok" in stdout
    rows = rows_of(out)
    assert sorted(rows) == sorted(["np-8_kernel-cubic_spline", "np-8_kernel-quintic_spline",
                                   "np-10_kernel-cubic_spline", "np-10_kernel-quintic_spline"])
    header = next(csv.reader(open(out / "results.csv")))
    assert header[:8] == ["run", "geometry.np", "physics.kernel", "status", "steps", "wall_s", "worker", "message"]
    table = read_results(out / "results.csv")
    for row in rows.values():
        assert row["status"] == "ok" and row["worker"].startswith("tcp://") and int(row["steps"]) > 0
    # each run is the run `sphlab run` makes with the same values, bit for bit
    for name, row in rows.items():
        plain = tmp_path / "plain" / name
        code, _, stderr = run_cli(["run", "plate", "--set", f"geometry.np={row['geometry.np']}", "--set",
                                   f"physics.kernel={row['physics.kernel']}", *PLATE, "-o", plain, "--quiet"], capsys)
        assert code == 0, stderr
        assert_same_run(plain, out / "runs" / name)
        metrics = json.loads((plain / "summary.json").read_text())["metrics"]
        csv_row = next(r for r in table if r["run"] == name)
        assert csv_row["max_abs_error"] == metrics["max_abs_error"]  # repr in the CSV: the same float
    # one figure per numeric metric and varied key, and the page that shows them
    metrics = numeric_metrics([{"metrics": json.loads((out / "runs" / n / "summary.json").read_text())["metrics"]}
                               for n in rows])
    assert "max_abs_error" in metrics
    figures = sorted(p.name for p in (out / "plots").glob("*.png"))
    assert len(figures) == 2 * len(metrics)
    assert "max_abs_error_vs_geometry.np.png" in figures
    page = (out / "report.html").read_text()
    assert all(name in page for name in rows) and page.count("<img") == len(figures)


def test_a_diverging_run_is_a_failed_row_and_the_others_go_on(tmp_path, capsys):
    out = tmp_path / "sweep"
    code, stdout, _ = run_cli(["sweep", "dambreak", "--vary", "time.dt=auto,0.01", "--set", "geometry.dx=0.0114",
                               "--set", "time.t_end=0.02", "--set", "output.plots=false", "-o", out, "--workers", "2",
                               "--quiet"], capsys)
    assert code == 1
    rows = rows_of(out)
    assert rows["dt-auto"]["status"] == "ok"
    assert rows["dt-0.01"]["status"] == "diverged"
    assert "run diverged at step" in rows["dt-0.01"]["message"]
    assert "diverged" in stdout and "1 of 2 runs ok" in stdout


@pytest.mark.parametrize("vary, named", [
    ("geometry.np", "--vary"),  # no values
    ("geometry.np=8,,10", "--vary"),  # an empty value
    ("geometry.np=8,8", "repeats"),
    ("geometry.nope=1,2", "geometry.nope"),  # not a key of the case
    ("geometry.np=8,many", "geometry.np"),  # not a whole number
    ("geometry.np=8,-3", "geometry.np"),  # out of bounds
])
def test_bad_vary_is_one_line_and_no_folder(tmp_path, capsys, vary, named):
    out = tmp_path / "sweep"
    code, _, stderr = run_cli(["sweep", "plate", "--vary", vary, "-o", out, "--workers", "1"], capsys)
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("sphlab: error: ") and named in lines[0], stderr
    assert not out.exists()


def test_bad_workers_and_set_and_vary_together(tmp_path, capsys):
    out = tmp_path / "sweep"
    for argv, named in ((["--workers", "0"], "--workers"),
                        (["--set", "geometry.np=9"], "geometry.np")):
        code, _, stderr = run_cli(["sweep", "plate", "--vary", "geometry.np=8,10", *argv, "-o", out], capsys)
        assert code == 2 and len(stderr.strip().splitlines()) == 1 and named in stderr, stderr
        assert not out.exists()


# about 4 s a run on one core: never steady (steady.tol = 0), a checkpoint every 10 % of the run
SLOW_PLATE = ["--set", "geometry.np=60", "--set", "time.t_end=3.0", "--set", "output.every=0.1",
              "--set", "output.plots=false", "--set", "steady.tol=0", "--set", "output.checkpoint_every=0.3"]


def sweep_process(out: Path) -> subprocess.Popen:
    argv = ["sweep", "plate", "--vary", "initial.T=0,10,20", *SLOW_PLATE, "-o", str(out), "--workers", "1", "--quiet"]
    return subprocess.Popen([sys.executable, "-m", "sphlab.cli", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def finished(out: Path) -> list[str]:
    done = []
    for summary in sorted((out / "runs").glob("*/summary.json")):
        try:
            if json.loads(summary.read_text())["status"] == "ok":
                done.append(summary.parent.name)
        except (OSError, ValueError, KeyError):
            pass
    return done


def group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def test_interrupt_then_rerun_skips_finished_runs(tmp_path):
    """SIGINT (Ctrl-C) after the first run: the sweep stops with exit status 130 and no process
    left; run again, the finished run is not rerun (its folder untouched) and the rest complete."""
    out = tmp_path / "sweep"
    proc = sweep_process(out)
    end = time.monotonic() + 300
    while not finished(out) and proc.poll() is None and time.monotonic() < end:
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    first = finished(out)
    assert len(first) == 1
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    deadline = time.monotonic() + 30
    while group_alive(proc.pid) and time.monotonic() < deadline:  # the workers shut down with the cluster
        time.sleep(0.1)
    assert not group_alive(proc.pid), "a process of the sweep is still running"
    kept = {p: p.stat().st_mtime_ns for p in (out / "runs" / first[0]).rglob("*")}
    assert len(finished(out)) < 3
    proc = sweep_process(out)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert "3 of 3 runs ok" in stdout
    assert {p: p.stat().st_mtime_ns for p in (out / "runs" / first[0]).rglob("*")} == kept
    rows = rows_of(out)
    assert all(r["status"] == "ok" for r in rows.values()) and len(rows) == 3


def test_an_existing_cluster_by_client_and_by_scheduler_address(tmp_path, capsys):
    """``sphlab.sweep(..., client=)`` runs on the given cluster and leaves it open; ``--scheduler``
    connects to the same cluster by its address; a finished sweep run again is skipped."""
    import sphlab
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        rows = sphlab.sweep("plate", {"geometry.np": [8, 10]}, settings={"time.t_end": 0.01, "output.plots": False},
                            out=tmp_path / "api", client=client)
        assert [r["run"] for r in rows] == ["np-8", "np-10"] and all(r["status"] == "ok" for r in rows)
        assert all(isinstance(r["metrics"]["max_abs_error"], float) for r in rows)
        worker = next(iter(client.scheduler_info()["workers"]))
        assert {r["worker"] for r in rows} == {worker}  # the given cluster's one worker ran them
        code, stdout, stderr = run_cli(["sweep", "plate", "--vary", "geometry.np=8,10", *PLATE, "-o",
                                        tmp_path / "api", "--scheduler", cluster.scheduler_address, "--quiet"], capsys)
        assert code == 0 and "2 of 2 runs ok" in stdout, stderr
        assert client.status == "running"  # the sweep left the cluster it was given alone
    assert {r["run"]: r["worker"] for r in read_results(tmp_path / "api" / "results.csv")} == \
        {"np-8": worker, "np-10": worker}  # skipped runs keep the worker that ran them


def test_no_scheduler_at_the_address_is_one_line(tmp_path, capsys):
    out = tmp_path / "sweep"
    code, _, stderr = run_cli(["sweep", "plate", "--vary", "geometry.np=8,10", "-o", out, "--scheduler",
                               "tcp://127.0.0.1:9"], capsys)
    assert code == 2 and len(stderr.strip().splitlines()) == 1 and "--scheduler" in stderr, stderr
    assert not out.exists()


def test_the_progress_text_shows_the_running_runs_simulated_time(tmp_path, capsys):
    """The bar's text: each started, unfinished run at the time of its latest snapshot; a finished
    run and one not started are not shown."""
    out = tmp_path / "sweep"
    code, _, stderr = run_cli(["run", "plate", "--set", "geometry.np=8", *PLATE, "-o", out / "runs" / "np-8",
                               "--quiet"], capsys)
    assert code == 0, stderr
    runs = [SweepRun("np-8", {}, {}, 0.01), SweepRun("np-10", {}, {}, 0.01)]
    assert running_text(out, runs) == ""  # np-8 finished, np-10 not started
    (out / "runs" / "np-8" / "summary.json").unlink()  # as if it were still running
    assert running_text(out, runs) == "np-8: t = 0.01/0.01 s"


def test_a_sweep_of_the_3d_dam_break_over_its_spacing(tmp_path, capsys):
    """``sphlab sweep dambreak3d --vary geometry.dx=...`` on a real local cluster (two runs of 10 ms):
    each run a row, the sensors' metrics columns; an NRMSE over a single 10 ms window is not
    defined and is left empty, not written as inf."""
    out = tmp_path / "sweep"
    code, stdout, stderr = run_cli(["sweep", "dambreak3d", "--vary", "geometry.dx=0.06,0.08", "--set",
                                    "time.t_end=0.01", "--set", "output.plots=false", "--set", "output.vtk=false",
                                    "-o", out, "--workers", "2", "--quiet"], capsys)
    assert code == 0, stderr
    rows = rows_of(out)
    assert sorted(rows) == ["dx-0.06", "dx-0.08"]
    assert all(r["status"] == "ok" and r["nrmse_H2"] == "" and r["mass_lost"] == "0.0" for r in rows.values())
