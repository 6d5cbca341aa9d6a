"""The ``sphlab`` command: bad input gives exit 2 and one line on stderr; a tiny plate run writes
the run folder of the contract, repeats from its case.toml, and exports bit-exact CSV."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import tomllib

import numpy as np
import pytest

import sphlab
from sphlab.cli import main
from sphlab.io.snapshots import list_snapshots, read_snapshot

KERNEL_NAMES = ("cubic_spline", "lucy_quartic", "new_quartic", "quintic_spline", "wendland_c2")
TINY_PLATE_PLOTTED = ["--set", "geometry.np=10", "--set", "time.t_end=0.01", "--set", "time.dt=1e-5"]
TINY_PLATE = [*TINY_PLATE_PLOTTED, "--set", "output.plots=false"]
CONSOLE = [sys.executable, "-c", "from sphlab.cli import console; console()"]  # the sphlab command's entry point


def run_cli(argv, capsys):
    """(exit code, stdout, stderr) of ``sphlab ARGV`` run in this process."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse errors exit from inside the parser
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(err: str, *needles: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    assert "Traceback" not in err
    assert line.startswith("sphlab: error: "), line
    for needle in needles:
        assert needle in line, (needle, line)
    return line


# -- bad input ------------------------------------------------------------------------------------

BAD_SETS = [
    # (case, --set items, words the one-line message must contain: the key and what it accepts)
    pytest.param("plate", ["geometry.npp=10"], ["'geometry.npp'", "geometry.np,", "physics.kernel"],
                 id="unknown-key"),
    pytest.param("plate", ["geometry.np=abc"], ["geometry.np", '"abc"', "an integer", ">= 4", "<= 2000"],
                 id="wrong-type"),
    pytest.param("plate", ["geometry.np=12.5"], ["geometry.np", "12.5", "an integer"], id="not-integer"),
    pytest.param("plate", ["geometry.np=-5"], ["geometry.np", "-5", ">= 4"], id="out-of-range-int"),
    pytest.param("dambreak", ["geometry.dx=-1"], ["geometry.dx", "-1", "> 0"], id="out-of-range-float"),
    pytest.param("tank", ["time.t_end=0"], ["time.t_end", "> 0"], id="zero-open-bound"),
    pytest.param("plate", ["physics.kernel=foo"], ["physics.kernel", '"foo"', *KERNEL_NAMES],
                 id="unknown-kernel"),
    pytest.param("plate", ["boundary.virtual=mirror"], ["boundary.virtual", '"mirror"', '"layered"', '"contour"'],
                 id="unknown-choice"),
    pytest.param("dambreak", ["neighbours.search=octree"], ["neighbours.search", '"grid"', '"direct"'],
                 id="unknown-search"),
    pytest.param("tank", ["geometry.dim=0"], ["geometry.dim", "0", "one of 2, 3"], id="unknown-integer-choice"),
    pytest.param("dambreak3d", ["geometry.box_x=3.5"], ["geometry.box_x", "inside the tank"], id="box-outside-tank"),
    pytest.param("dambreak3d", ["geometry.column_length=2.5"], ["geometry.column_length", "overlaps the box"],
                 id="column-over-box"),
    pytest.param("dambreak3d", ["probes.heights_x=0.496,0.992,1.488,4.0"], ["probes.heights_x", "outside the tank"],
                 id="gauge-outside-tank"),
    pytest.param("dambreak3d", ["probes.heights_x=0.7,0.992,1.488,2.638"], ["probes.heights_x", "inside the box"],
                 id="gauge-inside-box"),
    pytest.param("dambreak3d", ["probes.heights_x=0.5,1"], ["probes.heights_x", "four", "x positions"],
                 id="gauge-count"),
    pytest.param("dambreak3d", ["geometry.box_height=0.1"], ["geometry.box_height", "P4"], id="sensor-off-the-box"),
    pytest.param("dambreak3d", ["geometry.dx=0.1"], ["geometry.dx", "geometry.box_length"], id="box-too-coarse"),
    pytest.param("dambreak3d", ["geometry.column_height=1.2"], ["geometry.column_height", "geometry.tank_height"],
                 id="column-over-the-walls"),
    pytest.param("dambreak3d", ["boundary.type=collision"], ["boundary.type", '"particles"'], id="3d-walls"),
    pytest.param("plate", ["output.plots=maybe"], ["output.plots", "true or false"], id="not-bool"),
    pytest.param("plate", ["geometry.np"], ["geometry.np", "KEY=VALUE"], id="set-without-equals"),
    pytest.param("plate", ["=3"], ["KEY=VALUE"], id="set-without-key"),
    pytest.param("plate", ["geometry.np="], ["geometry.np=", "KEY=VALUE"], id="set-without-value"),
]


@pytest.mark.parametrize("case, sets, needles", BAD_SETS)
def test_bad_set_values(case, sets, needles, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", case, "-o", out, "--quiet"]
    for item in sets:
        argv += ["--set", item]
    code, stdout, err = run_cli(argv, capsys)
    assert code == 2
    assert_one_line_error(err, *needles)
    assert not out.exists()  # rejected before any output


def test_unknown_case_name(tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = run_cli(["run", "plait", "-o", out], capsys)
    assert code == 2
    assert_one_line_error(err, "'plait'", "plate", "tank", "dambreak", ".toml")
    assert not out.exists()


CASE_FILES = [
    pytest.param('case = "plate"\n[geometry\nnp = 12\n', ["bad.toml", "not valid TOML", "line 2"],
                 id="toml-syntax-error"),
    pytest.param('case = "plate"\n[geometry]\nnpp = 12\n', ["'geometry.npp'", "geometry.np,"], id="unknown-key"),
    pytest.param('case = "plate"\n[geometry]\nnp = "ten"\n', ["geometry.np", '"ten"', "an integer"],
                 id="wrong-type"),
    pytest.param('[geometry]\nnp = 12\n', ["bad.toml", '"case"', "plate"], id="no-case-key"),
    pytest.param('case = "plates"\n', ['"plates"', "plate", "tank", "dambreak"], id="unknown-case"),
    pytest.param('case = [1]\n', ["[1]", "plate", "tank", "dambreak"], id="case-not-a-string"),
]


@pytest.mark.parametrize("text, needles", CASE_FILES)
def test_bad_case_file(text, needles, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "run"
    code, _, err = run_cli(["run", path, "-o", out], capsys)
    assert code == 2
    assert_one_line_error(err, *needles)
    assert not out.exists()


def test_missing_and_unreadable_case_files(tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = run_cli(["run", tmp_path / "absent.toml", "-o", out], capsys)
    assert code == 2
    assert_one_line_error(err, "absent.toml", "does not exist")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00case")
    code, _, err = run_cli(["run", binary, "-o", out], capsys)
    assert code == 2
    assert_one_line_error(err, "binary.toml", "cannot be read")
    assert not out.exists()


def test_output_path_is_a_file(tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("not a folder\n", encoding="utf-8")
    code, _, err = run_cli(["run", "plate", "-o", target, "--quiet", *TINY_PLATE], capsys)
    assert code == 2
    assert_one_line_error(err, str(target), "is a file", "expected a run folder")
    assert target.read_text(encoding="utf-8") == "not a folder\n"  # left alone
    below = target / "run"  # a folder inside a file cannot be made either
    code, _, err = run_cli(["run", "plate", "-o", below, "--quiet", *TINY_PLATE], capsys)
    assert code == 2
    assert_one_line_error(err, str(below), str(target), "expected a run folder")


@pytest.mark.parametrize("argv, needles", [
    pytest.param([], ["COMMAND"], id="no-command"),
    pytest.param(["run"], ["CASE"], id="run-without-case"),
    pytest.param(["fly"], ["'fly'", "run", "cases"], id="unknown-command"),
    pytest.param(["cases", "--show", "plait"], ["'plait'", "plate", "tank", "dambreak"], id="show-unknown"),
    pytest.param(["export", "{tmp}", "--format", "xls"], ["xls", "csv", "vtk"], id="export-format"),
    pytest.param(["export", "{tmp}"], ["not a run folder", "case.toml"], id="export-not-a-run"),
])
def test_bad_commands(argv, needles, tmp_path, capsys):
    argv = [a.format(tmp=tmp_path) for a in argv]
    code, _, err = run_cli(argv, capsys)
    assert code == 2
    assert_one_line_error(err, *needles)
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_bad_input_through_the_interpreter(tmp_path):
    """The real entry point: exit 2, one line on stderr, nothing on stdout, no traceback."""
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "sphlab.cli", "run", "plate", "-o", str(out),
                           "--set", "physics.kernel=foo"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert_one_line_error(proc.stderr, "physics.kernel", *KERNEL_NAMES)
    assert not out.exists()


@pytest.mark.skipif(shutil.which("sphlab") is None, reason="the sphlab script is not on PATH")
def test_console_script_lists_cases():
    proc = subprocess.run(["sphlab", "cases"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0
    assert proc.stderr == ""
    assert {line.split()[0] for line in proc.stdout.splitlines()} == {"plate", "tank", "dambreak", "dambreak3d"}


def test_the_command_prints_the_result_then_where_the_report_is(tmp_path):
    """``sphlab run`` (the console entry point, in its own interpreter) prints the result as soon
    as the solver has written it, and last, once the figures and report are made, where the
    report is; it exits 0. Fails when the report line is missing or comes first, or when the
    entry point drops main's exit code (the second run, a bad kernel, must exit 2)."""
    out = tmp_path / "run"
    proc = subprocess.run([*CONSOLE, "run", "plate", "-o", str(out), "--quiet", *TINY_PLATE_PLOTTED],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("plate: 1000 steps"), lines
    assert any(line.startswith("  max_abs_error = ") for line in lines[1:-1]), lines
    assert lines[-1].startswith(f"  report: {out / 'report.html'} (the outputs after the solver: "), lines
    assert (out / "report.html").is_file()
    bad = subprocess.run([*CONSOLE, "run", "plate", "-o", str(tmp_path / "bad"), "--set", "physics.kernel=foo"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stdout == ""


def test_a_run_whose_output_nobody_reads_still_makes_its_outputs(tmp_path):
    """``sphlab run ... | head -1`` style: standard output is a pipe whose reader is gone before the
    result is printed. The run still makes its figures and report, exits 0 and writes nothing on
    stderr but perhaps its log (no traceback, no broken pipe). Fails when the broken pipe at the
    result stops the run before its outputs."""
    import os
    out = tmp_path / "run"
    read_end, write_end = os.pipe()
    os.close(read_end)  # nobody reads
    try:
        proc = subprocess.run([*CONSOLE, "run", "plate", "-o", str(out), "--quiet", *TINY_PLATE_PLOTTED],
                              stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=600)
    finally:
        os.close(write_end)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr and "error" not in proc.stderr
    assert (out / "report.html").is_file() and (out / "summary.json").is_file()


# -- listing cases --------------------------------------------------------------------------------

def test_cases_lists_the_builtin_cases(capsys):
    code, out, err = run_cli(["cases"], capsys)
    assert code == 0 and err == ""
    lines = out.strip().splitlines()
    assert sorted(line.split()[0] for line in lines) == ["dambreak", "dambreak3d", "plate", "tank"]
    assert all(len(line.split()) > 1 for line in lines)  # each with a description


@pytest.mark.parametrize("name", ["plate", "tank", "dambreak", "dambreak3d"])
def test_cases_show_prints_valid_toml(name, capsys):
    code, out, err = run_cli(["cases", "--show", name], capsys)
    assert code == 0 and err == ""
    table = tomllib.loads(out)
    assert table["case"] == name
    # every key of the case, once, at its default: the printout is a complete case file
    from sphlab.cases import builtin_cases
    from sphlab.config import flatten
    flat = flatten(table)
    del flat["case"]
    assert flat == {key: param.default for key, param in builtin_cases()[name].schema.items()}
    # the common default; "auto" where the kernel depends on the dimension (cubic spline in 2D)
    assert table["physics"]["kernel"] == ("auto" if name in ("tank", "dambreak3d") else "cubic_spline")
    assert table["neighbours"]["search"] == "grid"
    if name == "plate":
        assert table["geometry"]["np"] == 50 and table["boundary"]["virtual"] == "layered"


# -- a real, tiny run -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def plate_run(tmp_path_factory):
    """``sphlab run plate`` on a 10 x 10 plate for 1000 steps of 1e-5 s (about a second once
    compiled), its rerun from the written case.toml, and the CSV export of the first."""
    base = tmp_path_factory.mktemp("cli")
    first, second = base / "first", base / "second"
    results = {}
    for key, argv in (("first", ["run", "plate", "-o", first, "--quiet", *TINY_PLATE]),
                      ("second", ["run", first / "case.toml", "-o", second, "--quiet"]),
                      ("export", ["export", first, "--format", "csv"])):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
        results[key] = code
    return first, second, results


def test_run_writes_the_run_folder(plate_run):
    first, _, codes = plate_run
    assert codes["first"] == 0
    assert (first / "case.toml").is_file()
    assert (first / "snapshots").is_dir() and list_snapshots(first)
    summary = json.loads((first / "summary.json").read_text(encoding="utf-8"))
    for key in ("case", "sphlab_version", "particles", "steps", "t_end", "wall_s", "metrics", "status"):
        assert key in summary
    assert summary["case"] == "plate"
    assert summary["sphlab_version"] == sphlab.__version__
    assert summary["status"] == "ok"
    assert summary["particles"]["fluid"] == 100  # geometry.np = 10 per side
    assert summary["steps"] == 1000  # t_end / dt = 0.01 / 1e-5, exactly
    # 1000 additions of 1e-5: rounding of ~1000 ulps of 0.01 at most
    assert summary["t_end"] == pytest.approx(0.01, rel=1e-12)
    assert summary["wall_s"] > 0
    assert isinstance(summary["metrics"]["max_abs_error"], float)
    case = tomllib.loads((first / "case.toml").read_text(encoding="utf-8"))
    assert case["case"] == "plate"
    assert case["geometry"]["np"] == 10 and case["time"]["t_end"] == 0.01
    assert case["output"]["plots"] is False


def test_rerun_from_case_toml_repeats_the_metrics(plate_run):
    first, second, codes = plate_run
    assert codes["second"] == 0
    a = json.loads((first / "summary.json").read_text(encoding="utf-8"))
    b = json.loads((second / "summary.json").read_text(encoding="utf-8"))
    assert b["metrics"] == a["metrics"]  # identical: same inputs, deterministic sums
    assert (b["steps"], b["t_end"], b["particles"]) == (a["steps"], a["t_end"], a["particles"])
    assert (second / "case.toml").read_text(encoding="utf-8") == (first / "case.toml").read_text(encoding="utf-8")


def test_export_csv_reads_back_bit_exact(plate_run):
    first, _, codes = plate_run
    assert codes["export"] == 0
    snapshots = list_snapshots(first)
    exported = sorted((first / "export").glob("snapshot_*.csv"))
    assert [p.name for p in exported] == [f"snapshot_{i:04d}.csv" for i in range(len(snapshots))]
    times = []
    for snap, path in zip(snapshots, exported):
        t, _, data = read_snapshot(snap)
        lines = path.read_text(encoding="utf-8").splitlines()
        assert lines[0].startswith("# t = ")
        assert float(lines[0][len("# t = "):]) == t  # same float64, exactly
        times.append(t)
        rows = list(csv.reader(lines[1:]))
        header, body = rows[0], rows[1:]
        assert header[:3] == ["x", "y", "kind"]
        for name in ("vx", "vy", "rho", "p", "m", "T", "id"):
            assert name in header
        assert len(body) == len(data["x"])
        col = {name: [row[j] for row in body] for j, name in enumerate(header)}
        order = np.argsort(data["id"], kind="stable")  # rows are sorted by particle id
        assert set(col["kind"]) <= {"fluid", "virtual", "wall"}
        kinds = np.array(["fluid", "virtual", "wall"])[data["kind"][order]]
        assert col["kind"] == kinds.tolist()
        expected = {"x": data["x"][:, 0], "y": data["x"][:, 1], "vx": data["v"][:, 0], "vy": data["v"][:, 1]}
        expected.update({name: data[name] for name in ("rho", "p", "m", "T", "e") if name in data})
        for name, values in expected.items():
            back = np.array([float(v) for v in col[name]], dtype=np.float64)
            # the same 64 bits (signed zeros included), not merely close
            np.testing.assert_array_equal(back.view(np.int64), values[order].view(np.int64), err_msg=name)
        np.testing.assert_array_equal(np.array(col["id"], dtype=np.int64), data["id"][order])
    assert times == sorted(times) and times[0] == 0.0  # oldest first, starting at t = 0
    assert times[-1] == json.loads((first / "summary.json").read_text(encoding="utf-8"))["t_end"]
