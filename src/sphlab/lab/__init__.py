"""``sphlab lab``: the laboratory live in the browser.

A local web application (a Bokeh server) where a case is picked, its values changed (controls
generated from its schema, refused values shown beside their field with the command line's
message), and runs are started, paused, resumed, stopped and reset while their particles are
drawn live, coloured by a chosen field, beside the case's comparison with its reference (Martin &
Moyce for the dam break, the hydrostatic line for the tank, the Fourier series for the plate).
Two runs can go side by side, their curves on the same axes. Each run is an ordinary run folder
under the lab's root.

:func:`serve` is the command; :func:`show` draws the same page in a Jupyter notebook cell.
"""

from __future__ import annotations

from pathlib import Path

from .runs import MAX_RUNS, LabRuns


def serve(port: int = 5006, host: str = "127.0.0.1", *, open_browser: bool = True, root: str | Path = "runs/lab",
          max_runs: int = MAX_RUNS, log=None) -> int:
    """Serve the lab until Ctrl-C (:func:`.server.serve`); returns the exit status."""
    from .server import serve as _serve
    return _serve(port, host, open_browser=open_browser, root=root, max_runs=max_runs, log=log)


def show(root: str | Path = "runs/lab", notebook_url: str = "localhost:8888", max_runs: int = MAX_RUNS) -> None:
    """The lab in a Jupyter notebook cell (Bokeh runs the page's server inside the kernel);
    ``notebook_url``: where the notebook server is, as Bokeh's :func:`bokeh.io.show` takes it."""
    from bokeh.io import output_notebook, show as bokeh_show

    from .page import LabPage

    runs = LabRuns(root, max_runs)
    Path(root).mkdir(parents=True, exist_ok=True)
    output_notebook(hide_banner=True)
    bokeh_show(lambda doc: LabPage(runs, doc), notebook_url=notebook_url)
