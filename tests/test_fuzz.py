"""Hostile input: random and malformed case files and ``--set`` values thrown at ``sphlab run``.

Every example goes through the real command (:func:`sphlab.cli.main`, in this process): parsing,
the case file, the keys and their checks, building the particles, the set-up checks, the run
folder, the time loop with its events, the metrics and the summary. Only the compiled stepping is
stubbed (the state is left as it is, time jumps to the target), so that a valid case costs a few
milliseconds whatever its physics. Each example must end with exit status 0, or 2 with exactly one
line on stderr and no run folder; never a traceback.
"""

from __future__ import annotations

import datetime
import math
import shutil
import tempfile
import warnings
from pathlib import Path

import pytest
import tomli_w

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sphlab.cases import builtin_cases, resolve_case  # noqa: E402
from sphlab.config import CaseError, parse_set  # noqa: E402
from sphlab.cli import main  # noqa: E402
from sphlab.schemes.wcsph import WeaklyCompressible  # noqa: E402
from sphlab.schemes.heat import HeatConduction  # noqa: E402

CASES = builtin_cases()
KNOWN_KEYS = sorted({key for d in CASES.values() for key in d.schema} | {"case", "preset"})
# small enough that a valid case builds and writes in milliseconds (random keys may override)
BASE = {
    "plate": {"geometry.np": 8, "time.t_end": 1e-4, "output.every": 5e-5},
    "tank": {"geometry.np": 8, "time.t_end": 1e-3, "output.every": 5e-4},
    "dambreak": {"geometry.dx": 0.0114, "time.t_end": 3e-3, "output.every": 1e-3},
    "dambreak3d": {"geometry.dx": 0.08, "time.t_end": 3e-3, "output.every": 1e-3},
}
QUIET = {"output.plots": False, "output.vtk": False}

weird_numbers = st.sampled_from([
    0, -1, 1, 2, 3, 4, 10, 10**30, -10**30, 10**400, 0.0, -0.0, -1.5, 0.5, 1e-300, -1e-300, 1e300, 1e308,
    -1e308, 5e-324, math.nan, math.inf, -math.inf, 2.5, 0.95, 7.0, 1e-6, 0.25,
])
plausible_floats = st.sampled_from([1e-4, 3e-4, 1e-3, 2e-3, 0.01, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 1e-5, 4e-4])
plausible_ints = st.integers(min_value=-3, max_value=14)
text_values = st.sampled_from(["auto", "", "abc", "none", "paper", "modern", "grid", "direct", "cubic_spline",
                               "quintic_spline", "wendland_c2", "symplectic", "euler", "collision", "particles",
                               "lennard_jones", "open", "closed", "modified", "contour", "layered", "dimensions",
                               "fourtakas", "adami", "fixed", "\u00e9\u00e8", "a\nb", "x" * 300, "'", '"'])
scalars = st.one_of(
    weird_numbers, plausible_floats, plausible_ints, st.booleans(), text_values,
    st.floats(allow_nan=True, allow_infinity=True), st.integers(), st.text(max_size=12),
    st.just(datetime.date(1979, 5, 27)), st.just(datetime.time(7, 32)),
)
values = st.one_of(
    scalars, scalars, scalars,
    st.lists(scalars, max_size=3), st.dictionaries(st.sampled_from(["a", "b", "np"]), scalars, max_size=2),
)
keys = st.one_of(
    st.sampled_from(KNOWN_KEYS), st.sampled_from(KNOWN_KEYS), st.sampled_from(KNOWN_KEYS),
    st.sampled_from(["", ".", "time.", ".dt", "time..dt", "geometry.np.x", "Time.t_end", " time.dt ", "foo",
                     "geometry", "output", "physics.artificial_viscosity", "\u00fcml.aut", "a b", "x=y"]),
    st.text(max_size=15),
)


def toml_literal(value) -> str | None:
    """``value`` as the right-hand side of a TOML assignment (None if TOML cannot hold it)."""
    try:
        return tomli_w.dumps({"v": value}).partition("=")[2].strip()
    except (TypeError, ValueError):
        return None


@st.composite
def set_items(draw) -> str:
    kind = draw(st.sampled_from(["literal", "literal", "literal", "raw", "malformed"]))
    key = draw(keys)
    if kind == "literal":
        literal = toml_literal(draw(values))
        return f"{key}={literal if literal is not None else 'nan'}"
    if kind == "raw":
        return f"{key}={draw(st.text(max_size=20))}"
    return draw(st.sampled_from(["noequals", "=1", "time.dt=", "time.dt= ", "=", "==", "time.dt==1",
                                 "time.dt=[1,", "time.dt={", "time.dt=1e", "time.dt=0x1p3", "time.dt=1_0",
                                 "time.dt=--1", "geometry.np=1.0e1", "time.dt='1'", 'time.dt="1e-4"',
                                 "time.dt=1979-05-27", "time.dt=inf", "time.dt=nan", "time.dt=-inf",
                                 "case=plate", "case=tank", "preset=paper", "preset=[]"]))


KEEP_BASE = ("time.t_end", "output.every", "geometry.np", "geometry.dx")  # sizes stay the BASE ones


@st.composite
def plausible_item(draw, case: str) -> str:
    """A key of the case with a value it might accept: a choice, a flag, or the default scaled."""
    schema = CASES[case].schema
    key = draw(st.sampled_from([k for k in schema if k not in KEEP_BASE]))
    param = schema[key]
    if param.choices:
        value = draw(st.sampled_from(param.choices))
    elif param.kind == "bool":
        value = draw(st.booleans())
    elif isinstance(param.default, (int, float)) and not isinstance(param.default, bool):
        value = param.default * draw(st.sampled_from([0, 0.5, 0.8, 1, 1.25, 2, -1]))
        value = int(value) if param.kind == "int" else value
    else:
        value = draw(st.one_of(st.just(param.default), plausible_floats))
    return f"{key}={toml_literal(value)}"


@st.composite
def case_and_items(draw):
    case = draw(st.sampled_from(list(CASES)))
    item = st.one_of(plausible_item(case), plausible_item(case), set_items())
    return case, draw(st.lists(item, max_size=4))


@st.composite
def case_files(draw) -> str | bytes:
    """Text (or bytes) of a case file: valid TOML of random keys, a mutated case file, or garbage."""
    kind = draw(st.sampled_from(["valid", "valid", "table", "table", "mutated", "garbage", "bytes"]))
    if kind == "valid":  # a case with its small sizes and a few plausible keys
        name = draw(st.sampled_from(list(CASES)))
        lines = [f'case = "{name}"'] + [f"{k} = {toml_literal(v)}" for k, v in {**BASE[name], **QUIET}.items()]
        for item in draw(st.lists(plausible_item(name), max_size=3)):
            key, _, value = item.partition("=")
            if not any(line.startswith(f"{key} =") for line in lines):
                lines.append(f"{key} = {value}")
        return "\n".join(lines) + "\n"
    if kind == "table":
        table: dict = {}
        if draw(st.booleans()) or draw(st.booleans()):
            table["case"] = draw(st.one_of(st.sampled_from(list(CASES)), values))
            name = table["case"] if isinstance(table["case"], str) else ""
            for key, value in {**BASE.get(name, {}), **QUIET}.items():
                table[key] = value
        for _ in range(draw(st.integers(0, 4))):
            table[draw(keys)] = draw(values)
        nested: dict = {}
        for dotted, value in table.items():
            node, parts = nested, dotted.split(".") if dotted else [""]
            try:
                for part in parts[:-1]:
                    node = node.setdefault(part, {})
                    if not isinstance(node, dict):
                        raise TypeError
                node[parts[-1]] = value
            except TypeError:
                continue
        try:
            return tomli_w.dumps(nested)
        except (TypeError, ValueError):
            return "case = 1979-05-27\n"
    if kind == "mutated":
        name = draw(st.sampled_from(list(CASES)))
        lines = [f'case = "{name}"'] + [f"{k} = {toml_literal(v)}" for k, v in {**BASE[name], **QUIET}.items()]
        text = "\n".join(lines) + "\n"
        for _ in range(draw(st.integers(1, 3))):
            i = draw(st.integers(0, len(text)))
            op = draw(st.sampled_from(["insert", "delete", "replace"]))
            junk = draw(st.sampled_from(["[", "]", "=", '"', "\n", "#", ".", "-", "x", "\x00", "\ufeff", "1e999"]))
            if op == "insert":
                text = text[:i] + junk + text[i:]
            elif op == "delete":
                text = text[:i] + text[i + 1:]
            else:
                text = text[:i] + junk + text[i + 1:]
        return text
    if kind == "garbage":
        return draw(st.text(max_size=60))
    return draw(st.binary(max_size=40))


@pytest.fixture(scope="module")
def stub_stepping():
    """Compiled stepping replaced by a jump to the target time (the state stays as it is; a time
    to reach on the way is passed, as a long step would)."""
    def jump(self, particles, t, t_stop, max_steps, t_reach=None):
        return max_steps, t_stop

    mp = pytest.MonkeyPatch()
    mp.setattr(WeaklyCompressible, "advance", jump)
    mp.setattr(HeatConduction, "advance", jump)
    yield
    mp.undo()


MAX_FUZZ_SNAPSHOTS = 1000  # a drawn time.t_end or output.every may ask for 100,000 snapshots: minutes of writing


def few_snapshots(case: str | Path, items: list[str]) -> bool:
    """False where the case and items resolve to a run of more than MAX_FUZZ_SNAPSHOTS snapshots
    (valid input, but slow to write; the bound the run itself sets is tested below); True
    otherwise, bad input included."""
    try:
        params = resolve_case(case, dict(parse_set(item) for item in items))[1]
    except (CaseError, OSError, ValueError, TypeError):
        return True
    return params["time.t_end"] / params["output.every"] <= MAX_FUZZ_SNAPSHOTS


def check_outcome(argv, capsys, out: Path) -> None:
    with warnings.catch_warnings(record=True) as caught:  # the command line would print them
        warnings.simplefilter("always")
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse errors exit from inside the parser
            code = exc.code
    stdout, stderr = capsys.readouterr()
    stderr += "".join(f"python warning: {w.category.__name__}: {w.message}\n" for w in caught
                      if not issubclass(w.category, DeprecationWarning))
    hypothesis.event(f"exit {code}")
    assert "Traceback" not in stderr, stderr
    assert code in (0, 2), (argv, code, stderr)
    lines = stderr.strip().splitlines()
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith("sphlab: error: "), (argv, stderr)
        assert not out.exists(), (argv, sorted(p.name for p in out.rglob("*")))
    else:
        for line in lines:
            assert line.startswith(("warning: ", "compiling kernels")), (argv, stderr)
        assert (out / "summary.json").is_file() and (out / "case.toml").is_file()


@settings(max_examples=300, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(case_items=case_and_items())
def test_set_values(stub_stepping, capsys, case_items):
    case, items = case_items
    base = [f"{k}={toml_literal(v)}" for k, v in {**BASE[case], **QUIET}.items()]
    hypothesis.assume(few_snapshots(case, base + items))
    work = Path(tempfile.mkdtemp(prefix="sphlab-fuzz-"))
    try:
        out = work / "run"
        argv = ["run", case, "-o", str(out), "--quiet"]
        for item in base + items:
            argv += ["--set", item]
        check_outcome(argv, capsys, out)
    finally:
        shutil.rmtree(work, ignore_errors=True)


@settings(max_examples=250, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(content=case_files(), items=st.lists(set_items(), max_size=2),
       name=st.sampled_from(["case.toml", "case", "c.TOML", "weird name.toml"]))
def test_case_files(stub_stepping, capsys, content, items, name):
    work = Path(tempfile.mkdtemp(prefix="sphlab-fuzz-"))
    try:
        path = work / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
        hypothesis.assume(few_snapshots(path, items))
        out = work / "run"
        argv = ["run", str(path), "-o", str(out), "--quiet"]
        for item in items:
            argv += ["--set", item]
        check_outcome(argv, capsys, out)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def test_too_many_snapshots_is_bad_input(stub_stepping, capsys, tmp_path):
    """More than MAX_SNAPSHOTS (1e5) snapshots is refused before any work: one line naming
    output.every, exit 2, no folder."""
    out = tmp_path / "run"
    argv = ["run", "plate", "-o", str(out), "--quiet", "--set", "geometry.np=8", "--set", "output.every=1e-6"]
    code = main(argv)
    _, stderr = capsys.readouterr()
    assert code == 2 and len(stderr.strip().splitlines()) == 1 and "output.every" in stderr, stderr
    assert not out.exists()


@pytest.mark.parametrize("target", ["a file", "below a file", "empty"])
def test_bad_output_folders(stub_stepping, capsys, tmp_path, monkeypatch, target):
    monkeypatch.chdir(tmp_path)  # "-o ''" must not mean the current folder
    existing = tmp_path / "existing"
    existing.write_text("x")
    out = {"a file": "existing", "below a file": "existing/run", "empty": ""}[target]
    argv = ["run", "plate", "-o", out, "--quiet", "--set", "geometry.np=8", "--set", "time.t_end=1e-4"]
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    _, stderr = capsys.readouterr()
    assert code == 2 and len(stderr.strip().splitlines()) == 1 and "-o" in stderr, stderr
    assert [p.name for p in tmp_path.iterdir()] == ["existing"]
