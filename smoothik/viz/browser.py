"""Open a page in a real headless Chromium and report what it did (tests, screenshots).

:func:`check_page` loads a page (a recorded ``.html`` file or a live viewer's URL) in the
system's Chromium (Debian's ``chromium`` and ``chromium-driver``; nothing is downloaded),
driven headless through Selenium, and returns a :class:`PageReport`: the JavaScript errors
(uncaught exceptions, ``console.error``, failed loads), every URL the page requested, and a PNG
screenshot.  :func:`image_stats` says whether a screenshot shows something (not blank).

Needs the ``docs`` extra (selenium) and the Debian packages ``chromium chromium-driver``.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from smoothik.errors import MissingExtra, SmoothIKError

#: Chromium flags for a closed network: no background traffic, no first-run, no GPU (WebGL
#: runs on SwiftShader, in software).
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-dev-shm-usage", "--hide-scrollbars",
)
#: URL schemes a self-contained page may load from (its own file and embedded data).
LOCAL_SCHEMES = ("file", "data", "blob", "about")

# Installed before any script of the page runs: keeps every error and unhandled rejection.
_ERROR_HOOK = """
window.__smoothik_errors = [];
window.addEventListener('error', e => window.__smoothik_errors.push(
    'error: ' + (e.message || (e.target && (e.target.src || e.target.href)) || 'unknown')), true);
window.addEventListener('unhandledrejection', e => window.__smoothik_errors.push(
    'unhandled rejection: ' + String(e.reason)));
"""


class BrowserNotFound(SmoothIKError):
    """Chromium or its driver is not installed."""

    def __init__(self, what: str, looked: Sequence[str]) -> None:
        self.what = what
        self.looked = tuple(looked)
        super().__init__(f"{what} not found (looked for {', '.join(looked)}); "
                         "install it: apt-get install -y chromium chromium-driver")


@dataclass(frozen=True)
class PageReport:
    """What a page did in the browser.

    Attributes:
        url: the page's URL.
        errors: JavaScript errors and failed loads, in order.
        requests: every URL the page requested (``data:`` URLs cut to their scheme and type).
        screenshot: PNG of the viewport.
        title: the document's title.
    """

    url: str
    errors: tuple[str, ...]
    requests: tuple[str, ...]
    screenshot: bytes
    title: str

    def remote_requests(self, allowed_hosts: Sequence[str] = ()) -> tuple[str, ...]:
        """Requests to anything but the page itself, embedded data or ``allowed_hosts``."""
        out = []
        for url in self.requests:
            parsed = urlparse(url)
            if parsed.scheme in LOCAL_SCHEMES or parsed.scheme == "chrome-extension":
                continue
            if parsed.hostname in allowed_hosts:
                continue
            out.append(url)
        return tuple(out)


def find_chromium() -> tuple[str, str]:
    """Paths of the Chromium binary and of chromedriver (``$CHROMIUM``, ``$CHROMEDRIVER``
    first)."""
    names = [os.environ.get("CHROMIUM", ""), "chromium", "chromium-browser"]
    browser = next((p for n in names if n and (p := shutil.which(n))), None)
    if browser is None:
        raise BrowserNotFound("Chromium", [n for n in names if n])
    names = [os.environ.get("CHROMEDRIVER", ""), "chromedriver"]
    driver = next((p for n in names if n and (p := shutil.which(n))), None)
    if driver is None:
        raise BrowserNotFound("chromedriver", [n for n in names if n])
    return browser, driver


def _driver(width: int, height: int, profile: str) -> Any:
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        raise MissingExtra("the browser check", "selenium", extra="docs") from None
    browser, driver = find_chromium()
    options = webdriver.ChromeOptions()
    options.binary_location = browser  # with both paths given, Selenium downloads nothing
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={profile}")
    options.add_argument(f"--window-size={width},{height}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    return webdriver.Chrome(options=options, service=Service(executable_path=driver))


def _url(page: str | os.PathLike[str]) -> str:
    text = os.fspath(page)
    if urlparse(text).scheme in ("http", "https", "file"):
        return text
    return Path(text).resolve().as_uri()


def _requests(driver: Any) -> list[str]:
    urls = []
    for entry in driver.get_log("performance"):
        message = json.loads(entry["message"])["message"]
        if message.get("method") == "Network.requestWillBeSent":
            url = message["params"]["request"]["url"]
            urls.append(url.split(",", 1)[0] if url.startswith("data:") else url)
    return urls


def check_page(page: str | os.PathLike[str], *, width: int = 1000, height: int = 700,
               settle_s: float = 2.0, script: str | None = None,
               timeout_s: float = 120.0) -> PageReport:
    """Load ``page`` (a file path or URL) in headless Chromium and report on it.

    Args:
        page: the page.
        width, height: viewport size [px].
        settle_s: time to let the page draw after loading (and after ``script``) [s].
        script: JavaScript run in the page after loading (e.g. to pause an animation).
        timeout_s: page-load timeout [s].
    """
    with tempfile.TemporaryDirectory(prefix="smoothik-chromium-") as profile:
        driver = _driver(width, height, profile)
        try:
            driver.set_page_load_timeout(timeout_s)
            driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument",
                                   {"source": _ERROR_HOOK})
            driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", {
                "width": width, "height": height, "deviceScaleFactor": 1, "mobile": False})
            driver.get_log("performance")  # drop what the browser loaded before the page
            url = _url(page)
            driver.get(url)
            time.sleep(settle_s)
            if script:
                driver.execute_script(script)
                time.sleep(settle_s)
            errors = list(driver.execute_script("return window.__smoothik_errors || [];"))
            errors += [f"console {e['level'].lower()}: {e['message']}"
                       for e in driver.get_log("browser") if e["level"] == "SEVERE"]
            return PageReport(url, tuple(errors), tuple(_requests(driver)),
                              driver.get_screenshot_as_png(), driver.title)
        finally:
            driver.quit()


@dataclass(frozen=True)
class ImageStats:
    """How much a screenshot shows.

    Attributes:
        colours: number of distinct colours (RGB).
        background_share: share of the pixels of the most frequent colour (0 to 1).
        std: standard deviation of the grey levels (0 to 255).
    """

    colours: int
    background_share: float
    std: float

    @property
    def blank(self) -> bool:
        """True when the image is (nearly) one flat colour or a plain gradient."""
        return self.colours < 200 or self.background_share > 0.98 or self.std < 3.0


def image_stats(png: bytes) -> ImageStats:
    """:class:`ImageStats` of a PNG (needs Pillow, a dependency of matplotlib)."""
    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    flat = img.reshape(-1, 3)
    codes = (flat[:, 0].astype(np.int64) << 16) | (flat[:, 1].astype(np.int64) << 8) | flat[:, 2]
    _, counts = np.unique(codes, return_counts=True)
    return ImageStats(int(counts.size), float(counts.max() / codes.size),
                      float(img.mean(axis=2).std()))


#: JavaScript that pauses meshcat's animation at update ``{t}`` (its frames are updates).
SEEK_SCRIPT = ("viewer.animator.pause(); viewer.animator.seek({t} / {fps}); "
               "viewer.set_dirty();")


def seek_script(update: int, fps: float) -> str:
    """:data:`SEEK_SCRIPT` for update ``update`` of an animation at ``fps`` updates/s."""
    return SEEK_SCRIPT.format(t=int(update), fps=float(fps))


__all__ = [
    "BrowserNotFound",
    "ImageStats",
    "PageReport",
    "check_page",
    "find_chromium",
    "image_stats",
    "seek_script",
]
