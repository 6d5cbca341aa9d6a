"""Settings for the whole test suite."""

import os

from sphlab.post.report import STRICT_ENV

# A run whose animation or report.html cannot be written logs a warning and still succeeds; in
# the tests (and in the processes they start, which inherit the environment) it raises, so that
# such a failure fails the test instead of passing as an accepted warning line.
os.environ[STRICT_ENV] = "1"
