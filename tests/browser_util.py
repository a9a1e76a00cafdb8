"""Headless chromium for the viewer tests (Debian's ``chromium`` + ``chromium-driver``, driven by
selenium). ``make browser`` installs them when missing; without them these tests skip and say why."""
from __future__ import annotations

import os
import shutil

import pytest

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")


def find_browser() -> tuple[str | None, str | None, str]:
    """(browser binary, chromedriver binary, reason when one is missing)."""
    browser = os.environ.get("AUVFLEET_CHROMIUM") or next(
        (p for p in map(shutil.which, CHROMIUM_NAMES) if p), None)
    driver = os.environ.get("AUVFLEET_CHROMEDRIVER") or shutil.which("chromedriver")
    missing = [n for n, p in (("chromium", browser), ("chromedriver", driver)) if not (p and os.path.exists(p))]
    reason = ""
    if missing:
        reason = (f"{' and '.join(missing)} not installed: run `make browser` "
                  "(apt-get install chromium chromium-driver, needs root)")
    return browser, driver, reason


def chrome(width: int = 1280, height: int = 1000):
    """A headless chromium WebDriver with browser console logging on (skip if it cannot be had)."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.options import Options
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed (pip install 'auvfleet[browser]')")
    browser, driver, reason = find_browser()
    if reason:
        pytest.skip(reason)
    opts = Options()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              f"--window-size={width},{height}", "--hide-scrollbars", "--no-first-run",
              "--disable-extensions", "--disable-background-networking"):
        opts.add_argument(a)
    opts.binary_location = browser
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=opts)


def console_errors(driver) -> list[dict]:
    """SEVERE entries of the browser console since the last call."""
    return [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]


def wait_until(driver, js: str, timeout_s: float = 30.0):
    """Wait until the JavaScript expression ``js`` is truthy; returns its value."""
    from selenium.webdriver.support.ui import WebDriverWait
    return WebDriverWait(driver, timeout_s, poll_frequency=0.1).until(
        lambda d: d.execute_script(f"return ({js});"))
