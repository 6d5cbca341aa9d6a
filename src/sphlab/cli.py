"""The ``sphlab`` command.

Exit status: 0 done, 1 the run failed (diverged, validation outside tolerance), 2 bad input.
Errors are one line on stderr, without a traceback (set SPHLAB_DEBUG=1 to see one).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        print(f"sphlab: error: {message} (see sphlab --help)", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _one_line(exc) -> str:
    """An error message on one line: a value or a path may hold a line break or another control
    character; those are shown escaped (\\n)."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(exc))


def _overrides(items):
    from .config import parse_set
    out = {}
    for item in items or []:
        key, value = parse_set(item)
        out[key] = value
    return out


def cmd_cases(args) -> int:
    from .cases import builtin_cases
    from .config import describe
    cases = builtin_cases()
    if args.show:
        if args.show not in cases:
            from .config import CaseError
            raise CaseError(f"unknown case {args.show!r}; expected one of {', '.join(cases)}")
        print(f'case = "{args.show}"\n')
        print(describe(cases[args.show].schema))
        return EXIT_OK
    width = max(len(n) for n in cases)
    for name, definition in cases.items():
        print(f"{name:<{width}}  {definition.description}")
    return EXIT_OK


def _result_then_outputs(run) -> None:
    """``run(show)``, printing the solver's result (steps, wall time, metrics) as soon as it is
    written, while the figures, animation and report are still being made, and then, where the
    run wrote a report, where it is. Should the outputs then fail, their one-line error follows
    and the exit status (and the summary, then "failed") says so."""
    import time
    shown = []

    def show(result) -> None:
        try:
            _print_metrics(result)
            sys.stdout.flush()
        except OSError:  # piped into e.g. `head`, which closed early, or a full disk: the outputs are still made
            _stdout_to_devnull()
        shown.append((time.perf_counter(), time.time()))

    result = run(show)
    if not shown:  # (a finished run, not run again)
        _print_metrics(result)
        return
    report = Path(result.run_dir) / "report.html"
    if report.is_file() and report.stat().st_mtime >= shown[0][1] - 1.0:  # (this run's, not an earlier one's)
        print(f"  report: {report} (the outputs after the solver: {time.perf_counter() - shown[0][0]:.2f} s)")


def _stdout_to_devnull() -> None:
    """Standard output into /dev/null (its reader is gone): later prints, and the flush at exit,
    then write nowhere instead of failing."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass


def _print_metrics(result) -> None:
    s = result.summary
    print(f"{s['case']}: {s['steps']} steps to t = {s['t_end']:.6g} s in {s['wall_s']:.2f} s; "
          f"status {s['status']}; run folder {result.run_dir}")
    for key, value in s["metrics"].items():
        if isinstance(value, float):
            value = f"{value:.6g}"
        print(f"  {key} = {value}")


def _check_output(out: Path) -> None:
    """-o must be a folder or a path that can become one (no file at it or above it)."""
    from .config import CaseError
    for p in (out, *out.parents):
        if p.exists():
            if not p.is_dir():
                what = "is a file" if p == out else f"is below {p}, which is a file"
                raise CaseError(f"-o {out} {what}; expected a run folder (a new or existing directory)")
            return


def cmd_run(args) -> int:
    from .cases import load_case
    from .runner import run
    case = load_case(args.case, overrides=_overrides(args.set))
    if args.output is not None:
        if not args.output.strip():
            from .config import CaseError
            raise CaseError("-o needs a folder name (an empty name would mean the current folder)")
        _check_output(Path(args.output))
    _result_then_outputs(lambda show: run(case, args.output, progress=not args.quiet, on_result=show))
    return EXIT_OK


def cmd_resume(args) -> int:
    from .runner import resume
    _result_then_outputs(lambda show: resume(args.dir, progress=not args.quiet, on_result=show))
    return EXIT_OK


def _run_dir(path: str) -> Path:
    from .config import CaseError
    d = Path(path)
    if not (d / "case.toml").is_file():
        raise CaseError(f"{path} is not a run folder (no case.toml in it)")
    return d


def cmd_export(args) -> int:
    from .io.export import export_csv, export_vtk
    d = _run_dir(args.dir)
    written = export_csv(d) if args.format == "csv" else [export_vtk(d)]
    print(f"wrote {len(written)} file(s) under {d / 'export'}")
    return EXIT_OK


def cmd_plot(args) -> int:
    from .post.plotting import field_figure
    from .post.presentation import case_figures
    from .post.report import write_report
    d = _run_dir(args.dir)
    if args.field is None and args.time is None:
        paths = case_figures(d)
    else:
        paths = [field_figure(d, args.field, args.time)]
    for p in paths:
        print(p)
    if (d / "summary.json").is_file():
        print(write_report(d))
    return EXIT_OK


def cmd_animate(args) -> int:
    from .post.animation import animate
    from .post.report import write_report
    d = _run_dir(args.dir)
    print(animate(d, args.field, max_frames=args.frames, fps=args.fps, fmt="gif" if args.gif else None))
    if (d / "summary.json").is_file():
        write_report(d)
    return EXIT_OK


def cmd_report(args) -> int:
    from .post.report import write_report
    print(write_report(_run_dir(args.dir)))
    return EXIT_OK


def cmd_validate(args) -> int:
    from .validate import QUICK_NOTE, format_table, validate
    if args.output is not None:
        _check_output(Path(args.output))
    checks, ok = validate(args.cases, quick=args.quick, out=args.output, progress=not args.quiet)
    print(format_table(checks))
    if args.quick:
        print(f"({QUICK_NOTE})")
    print("all checks pass" if ok else "some checks are outside tolerance")
    return EXIT_OK if ok else EXIT_FAILED


def cmd_reproduce(args) -> int:
    from .reproduce import reproduce
    if args.output is not None:
        _check_output(Path(args.output))
    print(reproduce(args.output, quick=args.quick, sections=tuple(args.only or ()), overrides=_overrides(args.set),
                    workers=args.workers))
    return EXIT_OK


def cmd_study(args) -> int:
    from .study import plate_study
    plate_study(Path(args.output) if args.output else None, quick=args.quick, workers=args.workers)
    return EXIT_OK


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of at least 1")
    return value


def cmd_sweep(args) -> int:
    from .sweeps import parse_vary, sweep
    if args.output is not None:
        _check_output(Path(args.output))
    rows = sweep(args.case, parse_vary(args.vary), settings=_overrides(args.set), out=args.output, workers=args.workers,
                 scheduler=args.scheduler, progress=not args.quiet)
    failed = [r for r in rows if r["status"] != "ok"]
    width = max(len(r["run"]) for r in rows)
    for r in rows:
        wall = f"{r['wall_s']:.2f} s" if isinstance(r.get("wall_s"), (int, float)) else "-"
        print(f"{r['run']:<{width}}  {r['status']:<11} {wall}" + (f"  {r['message']}" if r.get("message") else ""))
    out = Path(args.output) if args.output else None
    print(f"{len(rows) - len(failed)} of {len(rows)} runs ok" + (f"; results in {out / 'results.csv'}" if out else ""))
    return EXIT_FAILED if failed else EXIT_OK


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number from 0 to 65535 (0: any free port)")
    return value


def cmd_lab(args) -> int:
    from .lab import serve
    root = Path(args.root)
    if root.exists() and not root.is_dir():
        print(f"sphlab: error: --root {root} exists and is not a folder; expected a folder for the lab's runs",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"sphlab: error: --root {root} cannot be made ({exc.strerror or exc}); expected a folder for the "
              f"lab's runs", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        return serve(args.port, args.host, open_browser=not args.no_browser, root=root, max_runs=args.max_runs)
    except OSError as exc:  # the port is taken, the host is not this machine's
        print(f"sphlab: error: the lab cannot listen on {args.host}:{args.port} ({exc.strerror or exc}); "
              f"choose another --port or --host", file=sys.stderr)
        return EXIT_BAD_INPUT


def cmd_bench(args) -> int:
    """Run the benchmarks package of a source checkout (``python -m benchmarks``) from here."""
    import importlib
    import importlib.util
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    spec = importlib.util.find_spec("benchmarks")
    bench = importlib.import_module("benchmarks") if spec is not None else None
    if bench is None or not hasattr(bench, "SECTIONS") or not hasattr(bench, "main"):
        print("sphlab: error: no sphlab benchmarks folder here; run `sphlab bench` from the sphlab "
              "source folder (the one that holds benchmarks/)", file=sys.stderr)
        return EXIT_BAD_INPUT
    return bench.main(args.bench_args, prog="sphlab bench")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    parser = _Parser(prog="sphlab", description="Smoothed Particle Hydrodynamics laboratory")
    parser.add_argument("--version", action="version", version=f"sphlab {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("cases", help="list the built-in cases")
    p.add_argument("--show", metavar="CASE", help="print a case's keys and defaults as TOML")
    p.set_defaults(func=cmd_cases)

    p = sub.add_parser("run", help="run a case")
    p.add_argument("case", metavar="CASE", help="a built-in case name or a .toml case file")
    p.add_argument("-o", "--output", metavar="DIR", help="run folder (default runs/<case>-<timestamp>)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a case key")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("resume", help="continue an interrupted run from its latest checkpoint")
    p.add_argument("dir", metavar="DIR", help="the run folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_resume)

    p = sub.add_parser("export", help="export a run's snapshots")
    p.add_argument("dir", metavar="DIR")
    p.add_argument("--format", choices=("csv", "vtk"), default="csv")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("plot", help="draw a run's figures (default: the case's own)")
    p.add_argument("dir", metavar="DIR")
    p.add_argument("--field", metavar="NAME", help="particles coloured by this snapshot field (p, rho, speed, T, ...)")
    p.add_argument("--time", metavar="T", type=float, help="the snapshot nearest to T seconds (default: the last)")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("animate", help="animate a run (plots/animation.mp4 with imageio-ffmpeg, else .gif)")
    p.add_argument("dir", metavar="DIR")
    p.add_argument("--field", metavar="NAME", help="colour by this snapshot field (default: the case's)")
    p.add_argument("--frames", metavar="N", type=int, default=60, help="at most N frames (default 60)")
    p.add_argument("--fps", metavar="N", type=int, default=10, help="frames per second (default 10)")
    p.add_argument("--gif", action="store_true", help="write a GIF even when MP4 is possible")
    p.set_defaults(func=cmd_animate)

    p = sub.add_parser("report", help="write DIR/report.html (settings, metrics, checks, figures)")
    p.add_argument("dir", metavar="DIR")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("validate", help="run cases at reference settings; table against the reference")
    p.add_argument("cases", metavar="CASE", nargs="*", help="plate, tank, dambreak (default: all)")
    p.add_argument("-o", "--output", metavar="DIR", help="folder of the runs (default runs/validate-<timestamp>)")
    p.add_argument("--quick", action="store_true", help="shorter tank run (1 s instead of 5 s), stated in the table")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("reproduce", help="the paper's results beside sphlab's, in one HTML report")
    p.add_argument("-o", "--output", metavar="DIR", help="folder (default runs/reproduce-<timestamp>)")
    p.add_argument("--quick", action="store_true", help="coarse resolutions and short times, stated in the report")
    p.add_argument("--only", action="append", choices=("plate", "tank", "dambreak"), metavar="SECTION",
                   help="run only this section (plate, tank or dambreak; repeatable); default all")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="set a case key in every tank and dam-break run (e.g. geometry.dx=0.0095)")
    p.add_argument("--workers", type=_positive_int, metavar="N",
                   help="worker processes of the local Dask cluster (default one per core)")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("study", help="the paper's parameter studies (plate: Figures 7 and 8)")
    p.add_argument("study_case", metavar="CASE", choices=("plate",))
    p.add_argument("-o", "--output", metavar="DIR")
    p.add_argument("--quick", action="store_true", help="coarse resolutions only")
    p.add_argument("--workers", type=_positive_int, metavar="N",
                   help="worker processes of the local Dask cluster (default one per core)")
    p.set_defaults(func=cmd_study)

    p = sub.add_parser("sweep", help="run every combination of varied case keys on a Dask cluster")
    p.add_argument("case", metavar="CASE", help="a built-in case name or a .toml case file")
    p.add_argument("--vary", action="append", required=True, metavar="KEY=V1,V2,...",
                   help="a case key and its values (repeatable: the runs are every combination)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="set a case key in every run")
    p.add_argument("-o", "--output", metavar="DIR", help="sweep folder (default runs/sweep-<timestamp>)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int, metavar="N",
                       help="worker processes of the local cluster (default one per core)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask cluster of this scheduler")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("lab", help="the laboratory live in the browser")
    p.add_argument("--port", type=_port, default=5006, metavar="N", help="port to listen on (default 5006; 0: any free port)")
    p.add_argument("--host", default="127.0.0.1", metavar="HOST",
                   help="address to listen on (default 127.0.0.1, this machine only)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser (print the address only)")
    p.add_argument("--root", default="runs/lab", metavar="DIR", help="folder of the lab's run folders (default runs/lab)")
    p.add_argument("--max-runs", type=_positive_int, default=4, metavar="N", help="runs at once at most (default 4)")
    p.set_defaults(func=cmd_lab)

    # every option after `bench` goes to the benchmarks (`sphlab bench --help` lists them)
    p = sub.add_parser("bench", help="speed and scaling benchmarks (from a source folder)",
                       prefix_chars="+", add_help=False)
    p.add_argument("bench_args", nargs=argparse.REMAINDER, metavar="OPTIONS")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from .config import CaseError
    from .simulation import Diverged, Interrupted, OutputError, WriteError
    try:
        return args.func(args)
    except (CaseError, OutputError) as exc:
        print(f"sphlab: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Diverged as exc:
        print(f"sphlab: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except WriteError as exc:  # e.g. disk full during the run
        print(f"sphlab: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except Interrupted as exc:  # SIGINT 130, SIGTERM 143; a checkpoint was written
        print(f"sphlab: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:  # output piped into e.g. `head`, which closed early
        _stdout_to_devnull()
        return EXIT_OK
    except KeyboardInterrupt:
        print("sphlab: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # never a traceback for a user
        if os.environ.get("SPHLAB_DEBUG"):
            raise
        print(f"sphlab: internal error: {exc.__class__.__name__}: {_one_line(exc)} (SPHLAB_DEBUG=1 shows details)",
              file=sys.stderr)
        return EXIT_FAILED


def console() -> None:
    """The ``sphlab`` command: :func:`main`, then out without Python's last garbage collection.

    At exit Python collects every object once more, and a run leaves many: Numba's typing and
    compiled-code objects. That collection walks them all, and nothing needs it: by then every
    file of the run is written and closed. ``gc.freeze()`` moves the objects out of its reach
    (the collection at exit skips frozen objects)."""
    import gc
    code = main()
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    console()
