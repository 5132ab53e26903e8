"""The service's web page in a real browser: Debian's headless Chromium, driven by
Selenium through Debian's chromedriver, against a ``pistonnes serve`` process. It
pastes a token, submits a malformed TOML (the error shows inline), a config whose trace
file turns out bad (the failed job's error shows) and the smoke config, waits for 100 %,
checks that the maps loaded and the best designs and the Parquet link are there, and
saves a screenshot (``PISTONNES_SCREENSHOT=docs/service.png`` regenerates docs/service.md's picture).

CI installs chromium (scripts/install_browser.sh) and must run this test: there a
missing browser fails it; elsewhere it is skipped, saying why.
"""

from __future__ import annotations

import os
import re
import shutil
import time
from pathlib import Path

import pytest

from tests import processes
from tests.service_helpers import SMOKE_TEXT, Server, make_token

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
WAIT_S = 300.0


def _missing() -> str:
    for module in ("selenium", "fastapi", "uvicorn"):
        try:
            __import__(module)
        except ImportError:
            return f"{module} is not installed (pip install -e '.[service]')"
    for path, package in ((CHROMIUM, "chromium"), (CHROMEDRIVER, "chromium-driver")):
        if not path.exists():
            return f"{path} is missing (Debian's {package}: bash scripts/install_browser.sh)"
    return ""


MISSING = _missing()
if MISSING and os.environ.get("CI"):
    raise RuntimeError(f"CI must run the browser test: {MISSING}")
pytestmark = pytest.mark.skipif(bool(MISSING), reason=MISSING or "ready")


def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for arg in (
        "--headless=new",
        "--no-sandbox",  # CI runs as root
        "--disable-dev-shm-usage",
        "--disable-gpu",
        "--disable-extensions",
        "--disable-crash-reporter",
        "--no-first-run",
        "--window-size=1280,1900",
    ):
        options.add_argument(arg)
    return webdriver.Chrome(options=options, service=Service(executable_path=str(CHROMEDRIVER)))


ROW_SCRIPT = """
for (const tr of document.querySelectorAll('#jobs tbody tr')) {
  const cells = tr.querySelectorAll('td');
  if (cells[1].textContent.startsWith(arguments[0]))
    return {state: tr.dataset.state, percent: tr.querySelector('.percent').textContent.trim(), text: tr.textContent};
}
return null;
"""


def until(driver, condition, what: str, timeout_s: float = WAIT_S):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"{what} after {timeout_s:.0f} s; page: {driver.find_element('tag name', 'body').text[:2000]}")


def test_the_web_page_submits_the_smoke_sweep_shows_progress_errors_maps_and_best(tmp_path):
    from selenium.webdriver.common.by import By

    traces = tmp_path / "traces"
    traces.mkdir()
    (traces / "p.csv").write_text("speed_rpm,theta_deg,p\n")  # no rows: found when the job runs
    root = tmp_path / "service"
    token = make_token(root, "alice")
    server = Server(root, "--traces", str(traces))
    before = processes.ours()
    driver = None
    try:
        driver = browser()
        driver.get(server.url + "/")
        driver.find_element(By.ID, "token").send_keys(token)
        driver.find_element(By.CSS_SELECTOR, "#token-form button").click()

        def submit(text: str, name: str):
            driver.find_element(By.ID, "config-name").clear()
            driver.find_element(By.ID, "config-name").send_keys(name)
            driver.execute_script("document.getElementById('config-text').value = arguments[0];", text)
            driver.find_element(By.ID, "submit-button").click()

        submit("[piston\nm_pis = 0.3\n", "bad.toml")
        error = until(driver, lambda: driver.find_element(By.ID, "submit-error").text, "no inline error")
        assert error.startswith("bad.toml:1: malformed TOML")
        traced = SMOKE_TEXT.replace("[solver]", '[pressure]\nmodel = "trace"\ntrace = "p.csv"\n\n[solver]')
        submit(traced, "traced.toml")
        until(driver, lambda: "queued job" in driver.find_element(By.ID, "submit-ok").text, "no job queued")
        assert driver.find_element(By.ID, "submit-error").text == ""
        submit(SMOKE_TEXT, "smoke.toml")
        until(driver, lambda: "smoke.toml" in driver.find_element(By.ID, "jobs").text, "the smoke job not listed")

        def row(name: str) -> dict | None:
            """The job row of config ``name``, read in one script (the list redraws each second)."""
            return driver.execute_script(ROW_SCRIPT, name)

        percents = set()

        def smoke_done():
            r = row("smoke.toml")
            if r is None:
                return False
            percents.add(r["percent"])
            return r["state"] == "succeeded"

        until(driver, smoke_done, "the smoke job did not succeed")
        assert row("smoke.toml")["percent"] == "100.0 %"
        assert len(percents) >= 2, f"the bar moved: {percents}"
        failed = row("traced.toml")
        assert failed["state"] == "failed"
        assert "the file has no rows" in failed["text"], "a failed job's error in the list"

        def maps_loaded():
            images = driver.find_elements(By.CSS_SELECTOR, "#maps img")
            loaded = driver.execute_script(
                "return Array.from(document.querySelectorAll('#maps img')).filter(i => i.complete && i.naturalWidth > 0).length"
            )
            return len(images) == 3 and loaded == 3

        until(driver, maps_loaded, "the three maps did not load")
        until(driver, lambda: driver.find_element(By.ID, "best-note").text, "no best designs shown")
        shown = driver.find_elements(By.CSS_SELECTOR, "#best tbody tr")
        note = driver.find_element(By.ID, "best-note").text
        # the smoke sweep's two evaluation cycles may leave no design significantly better over its starts
        assert note.startswith("ok designs significantly better") if shown else note.startswith("no design is")
        assert driver.find_element(By.ID, "parquet-link").text.startswith("designs.parquet")
        assert re.search(r"36 of 36 designs \(\d+ ok", driver.find_element(By.ID, "detail-summary").text)
        shot = tmp_path / "service.png"
        driver.save_screenshot(str(shot))
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        if os.environ.get("PISTONNES_SCREENSHOT"):
            shutil.copyfile(shot, os.environ["PISTONNES_SCREENSHOT"])
    finally:
        if driver is not None:
            driver.quit()
        assert server.stop(), server.output()
    left = processes.left_behind(before, timeout_s=15.0)
    assert left == [], f"browser processes left running: {[p.cmdline[:80] for p in left]}"
