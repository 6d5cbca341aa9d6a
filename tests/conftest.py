"""Settings for the whole test suite."""

import os

from sphlab.post.report import STRICT_ENV

# A run whose animation or report.html cannot be written logs a warning and still succeeds; in
# the tests (and in the processes they start, which inherit the environment) it raises, so that
# such a failure fails the test instead of passing as an accepted warning line.
os.environ[STRICT_ENV] = "1"


def headless_chromium(width: int = 1280, height: int = 2000):
    """A selenium driver of headless Chromium (:func:`sphlab.lab.headless.headless_chromium`); the
    test is skipped where it is missing (CI installs it and refuses to run without)."""
    import pytest

    from sphlab.lab.headless import BrowserMissing, headless_chromium as driver

    try:
        return driver(width, height)
    except BrowserMissing as exc:
        pytest.skip(str(exc))
