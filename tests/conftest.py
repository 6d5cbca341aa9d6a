"""Settings for the whole test suite."""

import os

from sphlab.post.report import STRICT_ENV

# A run whose animation or report.html cannot be written logs a warning and still succeeds; in
# the tests (and in the processes they start, which inherit the environment) it raises, so that
# such a failure fails the test instead of passing as an accepted warning line.
os.environ[STRICT_ENV] = "1"


def headless_chromium(width: int = 1280, height: int = 2000):
    """A selenium driver of headless Chromium (Debian: apt-get install chromium chromium-driver);
    the test is skipped where they are missing (CI installs them and refuses to run without)."""
    import shutil

    import pytest

    browser = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
                    if shutil.which(n)), None)
    if browser is None or shutil.which("chromedriver") is None:
        pytest.skip("chromium and chromedriver are not installed (Debian: apt-get install chromium chromium-driver)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                f"--window-size={width},{height}"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)
    driver.set_page_load_timeout(60)
    return driver
