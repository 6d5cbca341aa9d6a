"""Driving the lab's page from a program: a `sphlab lab` server process on a free port, and
its page in headless Chromium through selenium (real clicks and inputs, the page's document read
through BokehJS). The tests and the benchmarks use it; it needs selenium, and Chromium with its
driver (Debian: ``apt-get install chromium chromium-driver``)."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


class BrowserMissing(RuntimeError):
    """No Chromium (or no chromedriver, or no selenium) on this machine."""


def headless_chromium(width: int = 1280, height: int = 2000):
    """A selenium driver of headless Chromium; BrowserMissing where it cannot be had."""
    browser = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
                    if shutil.which(n)), None)
    if browser is None or shutil.which("chromedriver") is None:
        raise BrowserMissing("chromium and chromedriver are not installed (Debian: apt-get install chromium "
                             "chromium-driver)")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        raise BrowserMissing("selenium is not installed (pip install selenium)") from None
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                f"--window-size={width},{height}"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)
    driver.set_page_load_timeout(60)
    return driver


def wait_for(predicate, timeout: float, what: str, step: float = 0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


FIND = """
const name = arguments[0];
function find(root) {
  for (const el of root.querySelectorAll('*')) {
    if (el.classList && el.classList.contains(name)) return el;
    if (el.shadowRoot) { const f = find(el.shadowRoot); if (f) return f; }
  }
  return null;
}
return find(document);
"""
"""The element with a CSS class, through the shadow roots Bokeh draws its widgets in."""


class Lab:
    """A `sphlab lab` server process on a free port (its log in a temporary file, so that it never
    waits for a full pipe)."""

    def __init__(self, root: Path, env: dict | None = None):
        self.root = Path(root)
        self.log = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen([sys.executable, "-m", "sphlab.cli", "lab", "--port", "0", "--no-browser",
                                      "--root", str(root)], stdout=subprocess.PIPE, stderr=self.log, text=True,
                                     env=env)
        line = self.proc.stdout.readline()
        if not line.startswith("sphlab lab: http://127.0.0.1:"):
            self.kill()
            self.log.seek(0)
            raise RuntimeError(f"sphlab lab did not start: {line}{self.log.read()}")
        self.url = line.split()[-1]

    def children(self) -> list[int]:
        """The server's child processes now (its runs)."""
        found = []
        for entry in Path("/proc").iterdir():
            try:
                if entry.name.isdigit() and int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == self.proc.pid:
                    found.append(int(entry.name))
            except (OSError, ValueError, IndexError):
                pass
        return found

    def interrupt(self) -> int:
        self.proc.send_signal(signal.SIGINT)
        return self.proc.wait(60)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


class Page:
    """The lab's page in a browser: real clicks and inputs, the document read through BokehJS."""

    def __init__(self, driver, url: str):
        self.driver = driver
        driver.get(url)
        wait_for(lambda: driver.execute_script(
            "return !!(window.Bokeh && Bokeh.documents.length && Bokeh.documents[0].get_model_by_name('control:geometry.dx'))"),
            60, "the page")

    def element(self, css_class: str, inner: str):
        host = wait_for(lambda: self.driver.execute_script(FIND, css_class), 10, css_class)
        return self.driver.execute_script(f"return arguments[0].shadowRoot.querySelector('{inner}')", host)

    def type(self, key: str, text: str) -> None:
        """Type into a key's input as a user does (the value is sent on change)."""
        name = "control-" + key.replace(".", "-")
        box = self.element(name, "input")
        self.driver.execute_script("arguments[0].value = arguments[1]; arguments[0].dispatchEvent(new Event('change'))",
                                   box, text)
        wait_for(lambda: self.model(f"control:{key}", "value") == text, 10, f"{key} = {text}")

    def click(self, label: str) -> None:
        self.element(f"button-{label}", "button").click()

    def model(self, name: str, attribute: str):
        return self.driver.execute_script(
            f"const m = Bokeh.documents[0].get_model_by_name(arguments[0]); return m ? m.{attribute} : null;", name)

    def canvas_hash(self, css_class: str) -> int:
        """A checksum of the pixels of a plot (what is drawn)."""
        return self.driver.execute_script("""
            function canvases(root, out) {
              for (const el of root.querySelectorAll('*')) {
                if (el.tagName == 'CANVAS') out.push(el);
                if (el.shadowRoot) canvases(el.shadowRoot, out);
              }
              return out;
            }
            let sum = 0;
            for (const c of canvases(arguments[0].shadowRoot, [])) {
              if (!c.width || !c.height) continue;
              const pixels = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
              for (let i = 0; i < pixels.length; i += 4) { sum = (sum * 31 + pixels[i] + 7 * pixels[i + 1]) % 1000000007; }
            }
            return sum;""", self.driver.execute_script(FIND, css_class))

    def frames(self) -> dict:
        """The frame counts of the views (``window.sphlab_frames``: count, mean rate, ...)."""
        return self.driver.execute_script("return window.sphlab_frames || {}")
