"""The package's layers: no import cycles, and nothing below the time loop reaches up.

From the bottom: the registry of cases, kernels, neighbours, physics and the compiled schemes;
the cases' set-up (``cases/<name>/case.py``) and the references; the run-folder files (``io``);
the time loop (``simulation``); post-processing (``post``, and each case's ``figures.py``), which
finds a case through the registry only; the glue of a run (``case_outputs``, ``catalogue``), the
runner, the applications (validate, study, reproduce) and the command line on top. Imports are read from the
source (every ``import`` statement, also those inside functions), so a lazy import that closes a
cycle is caught as well.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "sphlab"
ABOVE_THE_LOOP = ("sphlab.post", "sphlab.case_outputs", "sphlab.catalogue", "sphlab.runner", "sphlab.validate",
                  "sphlab.study", "sphlab.reproduce", "sphlab.sweeps", "sphlab.lab", "sphlab.cli")


def module_name(path: Path) -> str:
    parts = ("sphlab",) + path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports() -> dict[str, set[str]]:
    """Module -> the sphlab modules it imports (``from . import x`` counts x where x is a module)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    found.add(sub if sub in modules else target)
            elif isinstance(node, ast.Import):
                found.update(alias.name for alias in node.names)
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def test_no_import_cycles():
    graph = imports()
    assert len(graph) > 40  # the walk found the package
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                cycle = path[path.index(target):] + [target] if target in path else [module, target]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if target not in state:
                visit(target, path + [target])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])


def test_nothing_below_the_time_loop_imports_post_processing():
    """The time loop, the schemes, the cases' set-up and the file formats never import figures,
    reports, validation or the command line (only the cases' ``figures`` modules belong to the
    post-processing layer)."""
    graph = imports()
    upper = lambda m: any(m == top or m.startswith(top + ".") for top in ABOVE_THE_LOOP)  # noqa: E731
    lower = [m for m in graph if not upper(m) and not m.endswith(".figures") and m != "sphlab"]
    assert "sphlab.simulation" in lower and "sphlab.cases.dambreak.case" in lower
    reaching_up = {m: sorted(t for t in graph[m] if upper(t) or t.endswith(".figures")) for m in lower}
    assert {m: t for m, t in reaching_up.items() if t} == {}


def module_strings(path: Path) -> set[str]:
    """The string constants of a module that name a sphlab module (what ``importlib`` would be
    given)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {node.value for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.startswith("sphlab.")}


def test_post_processing_imports_neither_the_cases_nor_the_loop():
    """``post`` reads run folders: it finds a case's presentation and acceptance through the
    registry (``sphlab.registry``), and never imports ``sphlab.cases`` or ``sphlab.simulation``,
    by an import statement or by name (``importlib``), so nothing there runs back up into the
    layers below it."""
    graph = imports()
    below = ("sphlab.cases", "sphlab.simulation")
    reaching = lambda m: any(m == b or m.startswith(b + ".") for b in below)  # noqa: E731
    post = [m for m in graph if m == "sphlab.post" or m.startswith("sphlab.post.")]
    assert "sphlab.post.presentation" in post and "sphlab.post.acceptance" in post
    assert {m: sorted(t for t in graph[m] if reaching(t)) for m in post if any(reaching(t) for t in graph[m])} == {}
    by_name = {}
    for module in post:
        path = PACKAGE.joinpath(*module.split(".")[1:])
        path = path / "__init__.py" if path.is_dir() else path.with_suffix(".py")
        named = sorted(s for s in module_strings(path) if reaching(s.rstrip(".")))
        if named:
            by_name[module] = named
    assert by_name == {}


def test_case_definitions_keep_no_run_state(tmp_path):
    """One definition serves every run of its case (several at once in a sweep's worker): a run
    keeps its per-run values itself (``sim.case_state``, ``sim.probes``), so a definition has
    no attributes of its own after runs of every case."""
    import sphlab
    from sphlab.cases import CASES
    tiny = {"plate": {"geometry.np": 8, "time.t_end": 0.005},
            "tank": {"geometry.np": 8, "time.t_end": 0.02},
            "dambreak": {"geometry.dx": 0.0114, "geometry.tank_length": 0.3, "time.t_end": 0.005}}
    for name, overrides in tiny.items():
        overrides = {**overrides, "output.plots": False, "output.vtk": False}
        result = sphlab.run(sphlab.load_case(name, overrides=overrides), out=tmp_path / name)
        assert result.summary["status"] == "ok"
    assert {name: vars(definition) for name, definition in CASES.items()} == {name: {} for name in CASES}


def test_the_loop_and_the_schemes_make_every_attribute_in_init(tmp_path):
    """Everything the time loop and a scheme hold is named in their ``__init__`` (a student reads
    it there): a run adds no attribute to either."""
    from sphlab.runner import simulation_for as simulation
    from sphlab.cases import load_case
    tiny = {"plate": {"geometry.np": 8, "time.t_end": 0.005},
            "dambreak": {"geometry.dx": 0.0114, "geometry.tank_length": 0.3, "time.t_end": 0.005}}
    for name, overrides in tiny.items():
        sim = simulation(load_case(name, overrides={**overrides, "output.plots": False, "output.vtk": False}),
                         tmp_path / name)
        before = {"loop": set(vars(sim)), "scheme": set(vars(sim.scheme))}
        sim.run()
        after = {"loop": set(vars(sim)), "scheme": set(vars(sim.scheme))}
        assert {k: after[k] - before[k] for k in after} == {"loop": set(), "scheme": set()}, name


def test_each_case_says_the_field_its_pictures_show():
    """The default field of ``sphlab plot --time`` and ``sphlab animate`` comes from the case's
    folder: the plate's temperature, the dam break's speed, the tank's pressure, and for the
    tank's modified form (snapshots with ``p_total``) the physical pressure, not P."""
    import numpy as np

    from sphlab.post.plotting import default_field
    one = np.zeros(3)
    assert default_field("plate", {"T": one}) == "T"
    assert default_field("dambreak", {"v": np.zeros((3, 2))}) == "speed"
    assert default_field("tank", {"p": one}) == "p"
    assert default_field("tank", {"p": one, "p_total": one}) == "p_total"
    assert default_field("no_such_case", {"p": one}) == "p"


def test_a_second_signal_stops_at_once_and_a_repeated_one_is_ignored(monkeypatch):
    """The first SIGINT sets the flag the loop reads between calls; the same signal delivered
    again within a second (a wrapper passing it on) changes nothing; one later stops the run at
    once, naming the latest checkpoint."""
    import signal
    import time

    import pytest

    from sphlab.simulation import Interrupted
    from sphlab.simulation.signals import SignalFlag
    flag = SignalFlag(lambda: "checkpoint_0003.h5")
    clock = [100.0]
    monkeypatch.setattr(time, "monotonic", lambda: clock[0])
    flag._handle(signal.SIGINT, None)
    assert flag.pending == signal.SIGINT
    clock[0] += 0.5
    flag._handle(signal.SIGINT, None)  # the same delivery passed on: ignored
    clock[0] += 2.0
    with pytest.raises(Interrupted) as stopped:
        flag._handle(signal.SIGTERM, None)
    assert stopped.value.exit_code == 143 and stopped.value.checkpoint == "checkpoint_0003.h5"


def test_probe_series_survive_a_checkpoint_in_their_column_order():
    """The probe recorder's state comes back with its columns in order even from a store that
    sorts keys (a checkpoint's JSON); a checkpoint with the probes' earlier form is refused in one
    line, not misread."""
    import json

    import pytest

    from sphlab.config import CaseError
    from sphlab.simulation.probes import ProbeRecorder
    recorder = ProbeRecorder()
    recorder.record({"height": {"t": 0.0, "h": 0.114}})
    recorder.record({"height": {"t": 0.01, "h": 0.11}})
    again = ProbeRecorder()
    again.restore(json.loads(json.dumps(recorder.state(), sort_keys=True)))
    assert list(again.tables["height"]) == ["t", "h"]
    assert again.tables == recorder.tables
    with pytest.raises(CaseError, match="earlier sphlab version"):
        ProbeRecorder().restore({"height": [[0.0, 0.114], [0.01, 0.11]]})
