"""The documentation agrees with the code: every default in the settings tables of the case
pages (docs/<case>.md, section "Settings") is the default that ``sphlab cases --show CASE``
prints from the case schema."""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path

import pytest

from sphlab.cases import builtin_cases
from sphlab.cli import main

DOCS = Path(__file__).resolve().parents[1] / "docs"
CASE_PAGES = {"plate": "plate.md", "tank": "tank.md", "dambreak": "dambreak.md", "dambreak3d": "dambreak3d.md"}


def shown_defaults(case: str, capsys) -> dict:
    """The defaults of ``sphlab cases --show CASE`` (TOML), as dotted keys."""
    assert main(["cases", "--show", case]) == 0
    table = tomllib.loads(capsys.readouterr().out)
    flat: dict = {}

    def walk(node, prefix):
        for key, value in node.items():
            if isinstance(value, dict):
                walk(value, f"{prefix}{key}.")
            else:
                flat[prefix + key] = value
    walk(table, "")
    return flat


def settings_rows(text: str) -> list[tuple[list[str], str]]:
    """(keys, default cell) of each row of the table under "## Settings"."""
    section = text.split("\n## Settings", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.startswith("|") or len(cells) < 3 or cells[0] in ("key", "") or set(cells[0]) <= set("-"):
            continue
        names = re.findall(r"`([^`]+)`", cells[0])
        assert names, line
        keys = []
        for name in names:
            if keys and name.startswith("."):  # `.beta` after `physics.artificial_viscosity.alpha`
                name = keys[0].rsplit(".", 1)[0] + name
            elif keys and "." not in name:  # `T_bottom` after `boundary.T_top`
                name = keys[0].rsplit(".", 1)[0] + "." + name
            keys.append(name)
        rows.append((keys, cells[1]))
    return rows


def parse_values(cell: str) -> list:
    """Values of a default cell: `"open"`, "auto", 1.0 m, 1e-4 s, 100, 0, 0, 0 °C, true."""
    values = []
    for part in cell.replace("`", "").split(","):
        part = part.strip()
        if part.startswith('"'):
            values.append(part[1:part.index('"', 1)])
            continue
        word = part.split()[0]
        if word in ("true", "false"):
            values.append(word == "true")
        else:
            values.append(float(word))
    return values


@pytest.mark.parametrize("case", list(CASE_PAGES))
def test_settings_tables_match_the_schema(case, capsys):
    defaults = shown_defaults(case, capsys)
    assert defaults.pop("case") == case
    assert defaults == {k: p.default for k, p in builtin_cases()[case].schema.items()}
    rows = settings_rows((DOCS / CASE_PAGES[case]).read_text(encoding="utf-8"))
    assert len(rows) >= 8, "the settings table was not found"
    for keys, cell in rows:
        values = parse_values(cell)
        if len(values) == 1:
            values = values * len(keys)
        assert len(values) == len(keys), (keys, cell)
        for key, value in zip(keys, values):
            assert key in defaults, f"docs/{CASE_PAGES[case]}: {key} is not a key of the {case} case"
            assert value == defaults[key], f"docs/{CASE_PAGES[case]}: {key} = {value!r}, the case: {defaults[key]!r}"


def test_the_own_case_example_runs_with_its_figures(tmp_path):
    """The example of docs/custom_cases.md (a case defined in a script, with its own figures)
    runs as printed, shortened to 0.02 s of simulated time: its run folder holds the summary, the
    figures of its ``presentation`` (a field picture at the last snapshot and the animation) and a
    report that shows them. It fails when the example no longer matches the package (a moved
    module, a renamed hook)."""
    import subprocess
    import sys

    text = (DOCS / "custom_cases.md").read_text(encoding="utf-8")
    (code,) = [block for block in re.findall(r"```python\n(.*?)```", text, re.S) if "definition = DropCase()" in block]
    assert '{"physics.c0": 20.0}' in code and '"runs/drop"' in code
    code = code.replace('{"physics.c0": 20.0}', '{"physics.c0": 20.0, "time.t_end": 0.02, "output.every": 0.01}')
    code = code.replace('"runs/drop"', repr(str(tmp_path / "drop")))
    code = code.replace('field_figure(run_dir, "p", 0.2)', 'field_figure(run_dir, "p", 0.01)')
    script = tmp_path / "drop.py"
    script.write_text(code, encoding="utf-8")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split()[0] == "ok"
    run_dir = tmp_path / "drop"
    plots = {p.name for p in (run_dir / "plots").iterdir()}
    assert {"field_speed_t0.0200.png", "field_p_t0.0100.png"} <= plots, plots
    assert any(name.startswith("animation.") for name in plots), plots
    report = (run_dir / "report.html").read_text(encoding="utf-8")
    assert report.count("<img") >= 2


def test_every_name_of_the_code_tour_exists():
    """docs/code_tour.md walks through the code by name: every ``sphlab.x.y`` it cites is a module
    or an attribute of one (``Simulation.method`` names a method of the time loop), so the page
    fails here as soon as a rename leaves it behind."""
    import importlib

    from sphlab.simulation import Simulation

    text = (DOCS / "code_tour.md").read_text(encoding="utf-8")
    names = set(re.findall(r"`(sphlab(?:\.\w+)+)`", text))
    methods = set(re.findall(r"`Simulation\.(\w+)`", text))
    assert len(names) > 30 and methods
    missing = []
    for name in sorted(names):
        parts = name.split(".")
        for k in range(len(parts), 0, -1):  # the longest importable module, then attributes
            try:
                obj = importlib.import_module(".".join(parts[:k]))
            except ModuleNotFoundError:
                continue
            for attr in parts[k:]:
                obj = getattr(obj, attr, None)
            if obj is None:
                missing.append(name)
            break
    missing += [f"Simulation.{m}" for m in methods if not hasattr(Simulation, m)]
    assert missing == []
    # the layer tree names every package and top-level module of src/sphlab
    package = Path(__file__).resolve().parents[1] / "src" / "sphlab"
    tree = text.split("```", 2)[1]
    shown = set(re.findall(r"^\s{2}(\w+(?:\.py|/))", tree, re.M)) | set(re.findall(r"(\w+\.py)", tree))
    present = {p.name + "/" for p in package.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    present |= {p.name for p in package.glob("*.py") if not p.name.startswith("_")}
    assert present - shown == set()


def test_a_new_case_folder_and_two_registry_lines_make_a_built_in_case(tmp_path):
    """The folder of docs/custom_cases.md ("A new built-in case"), written into a copy of the
    package with the two registry lines the page names (its definition in ``cases/__init__.py``,
    its figures in ``catalogue.py``), is a built-in case: ``sphlab cases``
    lists it and ``sphlab run drop`` (shortened) runs it with its figures and a report that
    shows its acceptance check. Nothing else of the package is edited."""
    import shutil
    import subprocess
    import sys

    package = Path(__file__).resolve().parents[1] / "src" / "sphlab"
    copy = tmp_path / "src" / "sphlab"
    shutil.copytree(package, copy, ignore=shutil.ignore_patterns("__pycache__"))
    text = (DOCS / "custom_cases.md").read_text(encoding="utf-8")
    section = text.split("## A new built-in case", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n# (src/sphlab/cases/drop/\S+)\n(.*?)```", section, re.S)
    assert {Path(name).name for name, _ in blocks} == {"__init__.py", "case.py", "figures.py", "acceptance.py"}
    for name, code in blocks:
        target = tmp_path / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(code, encoding="utf-8")
    registry = copy / "cases" / "__init__.py"
    source = registry.read_text(encoding="utf-8")
    assert "(PLATE, TANK, DAMBREAK, DAMBREAK3D)" in source
    source = source.replace("from .tank import CASE as TANK\n", "from .tank import CASE as TANK\nfrom .drop import CASE as DROP\n")
    registry.write_text(source.replace("(PLATE, TANK, DAMBREAK, DAMBREAK3D)", "(PLATE, TANK, DAMBREAK, DAMBREAK3D, DROP)"),
                        encoding="utf-8")
    catalogue = copy / "catalogue.py"
    source = catalogue.read_text(encoding="utf-8")
    assert '("dambreak3d", dambreak3d_figures)' in source
    source = source.replace("from .cases.tank import figures as tank_figures\n",
                            "from .cases.tank import figures as tank_figures\nfrom .cases.drop import figures as drop_figures\n")
    catalogue.write_text(source.replace('("dambreak3d", dambreak3d_figures)',
                                        '("dambreak3d", dambreak3d_figures), ("drop", drop_figures)'), encoding="utf-8")

    env = dict(os.environ, PYTHONPATH=str(tmp_path / "src"))
    cli = [sys.executable, "-c", "import sys; from sphlab.cli import main; sys.exit(main(sys.argv[1:]))"]
    listed = subprocess.run([*cli, "cases"], capture_output=True, text=True, env=env, timeout=300)
    assert listed.returncode == 0 and "drop" in {line.split()[0] for line in listed.stdout.splitlines()}
    out = tmp_path / "run"
    done = subprocess.run([*cli, "run", "drop", "--set", "time.t_end=0.02", "--set", "output.every=0.01",
                           "--set", "geometry.dx=0.01", "-o", str(out), "--quiet"],
                          capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (out / "plots" / "field_speed_t0.0200.png").is_file()
    report = (out / "report.html").read_text(encoding="utf-8")
    assert "max_speed" in report and "cases/drop/acceptance.py" in report and "all checks pass" in report
