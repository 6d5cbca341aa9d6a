"""sphlab's speed and scaling benchmarks, run on demand (never part of the tests' pass/fail).

Run from the source folder::

    python -m benchmarks                      # every section, 3 runs per figure
    python -m benchmarks --only step,search --sizes 1e3,1e4 --repeat 5
    python -m benchmarks --only peers         # beside PySPH (pip install -e ".[peers]")
    sphlab bench --only compile               # the same, through the command line

Sections (``--only``):

* ``cases``: the paper's cases at the paper's settings (plate 90 x 90 to steady state, tank
  50 x 50 for 5 s, the dam break's two columns with both presets to 0.3 s) with the paper's
  reported CPU times beside them (:mod:`benchmarks.cases`);
* ``step``: one full fluid step on a dam-break-like block from 1e3 to 1e6 particles, in 2D and
  in 3D (``--dims``): time per step, particle-steps and pair interactions per second
  (:mod:`benchmarks.step`);
* ``search``: neighbour search alone, direct and grid (:mod:`benchmarks.search`);
* ``compile``: JIT compile time on a cold cache and start-up on a warm one (:mod:`benchmarks.startup`);
* ``whole``: the default ``sphlab run dambreak`` with its outputs, as a user runs it: solver time,
  time to the result, the whole command and their ratios (:mod:`benchmarks.whole`);
* ``memory``: peak resident memory per particle at 1e6 particles, in 2D and 3D
  (:mod:`benchmarks.memory`);
* ``peers``: sphlab's default dam break beside PySPH's WCSPH scheme on the same particles and
  constants, alternating runs in fresh processes, with the same thread count (``--threads``,
  default 2): both solver times, their ratio, step counts and surge fronts at t = 0.1 and
  0.2 s, and the settings that differ (:mod:`benchmarks.peers`). PySPH is an optional extra
  (``pip install -e ".[peers]"``); without it the section is skipped with a note.

Every figure is the median of ``--repeat`` runs (default 3) with their min and max. The table is
printed and written as JSON (``benchmarks/results/<timestamp>.json``, or ``-o PATH``) together
with the machine: CPU model, cores, NumPy and Numba versions, Numba's threads, and the sections'
notes (printed below the table). Timings on a shared machine vary: compare medians measured in
one session.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

SECTIONS = ("cases", "step", "search", "compile", "whole", "memory", "peers", "lab")


def _int_list(text: str) -> list[int]:
    try:
        return [int(float(v)) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None


def _sections(text: str) -> list[str]:
    names = [v.strip() for v in text.split(",") if v.strip()]
    bad = [n for n in names if n not in SECTIONS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown section(s) {', '.join(bad) or text!r}; "
                                         f"choose from {', '.join(SECTIONS)}")
    return names


def build_parser(prog: str = "python -m benchmarks") -> argparse.ArgumentParser:
    from .memory import DEFAULT_SIZE
    from .search import DEFAULT_DIRECT_MAX
    from .step import DEFAULT_INTEGRATORS, DEFAULT_SIZES

    p = argparse.ArgumentParser(prog=prog, description="sphlab speed and scaling benchmarks")
    p.add_argument("--only", type=_sections, default=list(SECTIONS), metavar="SECTIONS",
                   help=f"comma-separated sections to run (default all: {','.join(SECTIONS)})")
    p.add_argument("--repeat", type=int, default=3, metavar="N", help="runs per figure (default 3)")
    p.add_argument("--sizes", type=_int_list, default=list(DEFAULT_SIZES), metavar="N,...",
                   help="particle counts of the step and search sections (default 1e3,1e4,1e5,1e6)")
    p.add_argument("--steps", type=int, default=0, metavar="N",
                   help="steps per step measurement (default: about 1e7 particle-steps, 100 to 5000)")
    p.add_argument("--integrators", type=lambda s: [v for v in s.split(",") if v],
                   default=list(DEFAULT_INTEGRATORS), metavar="NAMES",
                   help="integrators of the step section (default predictor_corrector,symplectic)")
    p.add_argument("--dims", type=lambda s: [int(v) for v in s.split(",") if v], default=[2, 3], metavar="D,...",
                   help="dimensions of the step and memory sections (default 2,3)")
    p.add_argument("--direct-max", type=int, default=DEFAULT_DIRECT_MAX, metavar="N",
                   help=f"largest N for the direct search (default {DEFAULT_DIRECT_MAX})")
    p.add_argument("--cases", type=lambda s: [v for v in s.split(",") if v], default=None, metavar="NAMES",
                   help="only the paper cases whose names contain one of these words (e.g. plate,tank)")
    p.add_argument("--case-t-end", type=float, default=0.0, metavar="SECONDS",
                   help="stop every paper case (and the peers' dam break) at this time instead (a smoke test; "
                        "not the paper's settings)")
    p.add_argument("--memory-size", type=lambda s: int(float(s)), default=DEFAULT_SIZE, metavar="N",
                   help="particles of the memory section (default 1e6)")
    p.add_argument("--threads", type=int, default=0, metavar="N",
                   help="Numba threads (default: Numba's); in the peers section, both codes' threads (default 2)")
    p.add_argument("-o", "--output", metavar="PATH", help="JSON file (default benchmarks/results/<timestamp>.json)")
    return p


def main(argv: list[str] | None = None, prog: str = "python -m benchmarks") -> int:
    """Run the selected sections; print the table; write the JSON. Exit status 0, or 1 when a
    section failed (the others still run), 2 for bad options."""
    args = build_parser(prog).parse_args(argv)
    if args.repeat < 1:
        print("benchmarks: error: --repeat must be at least 1", file=sys.stderr)
        return 2
    from . import cases, lab, memory, peers, search, startup, step, whole
    from .common import RESULTS_DIR, describe_machine, format_table, log, machine_info, threading_layer, write_json

    if not args.dims or any(d not in (2, 3) for d in args.dims):
        print(f"benchmarks: error: --dims must be 2, 3 or 2,3, got {','.join(map(str, args.dims))}", file=sys.stderr)
        return 2
    bad = [i for i in args.integrators if i not in step.EVALUATIONS]
    if bad:
        print(f"benchmarks: error: unknown integrator(s) {', '.join(bad)}; choose from "
              f"{', '.join(step.EVALUATIONS)}", file=sys.stderr)
        return 2
    if args.threads:
        import numba
        numba.set_num_threads(args.threads)
    runners = {"cases": cases.run, "step": step.run, "search": search.run, "compile": startup.run,
               "whole": whole.run, "memory": memory.run, "peers": peers.run, "lab": lab.run}
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = Path(args.output) if args.output else RESULTS_DIR / f"{stamp}.json"
    machine = machine_info()
    log(describe_machine(machine))
    document = {"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "argv": list(argv if argv is not None else sys.argv[1:]),
                "settings": {k: v for k, v in vars(args).items() if k != "output"}, "machine": machine,
                "rows": [], "notes": [], "errors": []}
    if args.repeat < 3:
        log(f"note: --repeat {args.repeat}: fewer than 3 runs per figure")
    for section in args.only:
        t0 = time.perf_counter()
        try:
            result = runners[section](args)
            rows, notes = result if isinstance(result, tuple) else (result, [])  # (rows, notes) or rows
            document["rows"].extend(rows)
            document["notes"].extend(notes)
        except KeyboardInterrupt:
            document["errors"].append(f"{section}: interrupted")
            log(f"{section}: interrupted")
            break
        except Exception as exc:  # one section failing does not lose the others
            document["errors"].append(f"{section}: {exc.__class__.__name__}: {exc}")
            log(f"{section}: FAILED: {exc.__class__.__name__}: {exc}")
        document.setdefault("section_s", {})[section] = time.perf_counter() - t0
        machine["threading_layer"] = threading_layer()
        write_json(out, document)
    machine["threading_layer"] = threading_layer()
    document["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    write_json(out, document)
    print(describe_machine(machine))
    print(format_table(document["rows"]))
    for note in document["notes"]:
        print(f"note: {note}")
    for err in document["errors"]:
        print(f"error: {err}")
    print(f"wrote {out}")
    return 1 if document["errors"] else 0
