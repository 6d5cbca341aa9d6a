"""``sphlab lab``: the lab's web server (a Bokeh server: Tornado, one document per tab over a
websocket), its run folders under one root (served read-only at ``/runs/<name>/`` for the
reports), and its shutdown: Ctrl-C (SIGINT) or SIGTERM stops every run with its checkpoint, then
the server, and the process exits with status 130 (SIGINT) or 143 (SIGTERM)."""

from __future__ import annotations

import signal
import socket
import sys
import webbrowser
from pathlib import Path

from bokeh.application import Application
from bokeh.application.handlers.function import FunctionHandler
from bokeh.server.server import Server
from tornado.web import StaticFileHandler

from .page import LabPage
from .runs import MAX_RUNS, LabRuns

DEFAULT_PORT = 5006
SESSION_CHECK_MS = 500
"""How often the server looks for sessions whose tab has closed; a closed tab's runs stop within
about a second (:data:`SESSION_LIFETIME_MS` more)."""
SESSION_LIFETIME_MS = 500


class RunFiles(StaticFileHandler):
    """The run folders under the lab's root, read-only (the report links to ``runs/<name>/report.html``)."""


def free_port(host: str) -> int:
    """A port nobody listens on now (for ``--port 0``)."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def application(runs: LabRuns) -> Application:
    """The lab's Bokeh application: one :class:`~.page.LabPage` per session."""
    return Application(FunctionHandler(lambda doc: LabPage(runs, doc), trap_exceptions=True))


def serve(port: int = DEFAULT_PORT, host: str = "127.0.0.1", *, open_browser: bool = True,
          root: str | Path = "runs/lab", max_runs: int = MAX_RUNS, log=None) -> int:
    """Serve the lab until SIGINT or SIGTERM; returns the exit status (130 or 143)."""
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    runs = LabRuns(root, max_runs)
    if port == 0:
        port = free_port(host)
    shown_host = "127.0.0.1" if host in ("127.0.0.1", "localhost") else host
    origins = [f"{host}:{port}", f"localhost:{port}", f"127.0.0.1:{port}"]
    if host in ("0.0.0.0", "::"):
        origins.append(f"{socket.gethostname()}:{port}")
    server = Server({"/": application(runs)}, port=port, address=host, allow_websocket_origin=origins,
                    extra_patterns=[(r"/runs/(.*)", RunFiles, {"path": str(root.resolve())})],
                    check_unused_sessions_milliseconds=SESSION_CHECK_MS,
                    unused_session_lifetime_milliseconds=SESSION_LIFETIME_MS)
    server.start()
    url = f"http://{shown_host if host != '0.0.0.0' else socket.gethostname()}:{server.port}/"
    print(f"sphlab lab: {url}", flush=True)
    log(f"run folders go to {root}; Ctrl-C stops the lab (runs stop with a checkpoint)")
    if host not in ("127.0.0.1", "localhost", "::1"):
        log(f"warning: the lab listens on {host}: anyone who can reach this machine can start runs")
    received: list[int] = []

    def shut_down(signum: int) -> None:
        if received:
            return
        received.append(signum)
        log("stopping the runs ...")
        runs.stop_all()
        server.io_loop.stop()

    loop = server.io_loop.asyncio_loop
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, shut_down, sig)
    if open_browser:
        server.io_loop.add_callback(lambda: webbrowser.open(url))
    try:
        server.io_loop.start()
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        runs.stop_all()
        server.stop()
    return 128 + (received[0] if received else signal.SIGINT)
