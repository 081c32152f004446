"""A report page in a real headless browser: Debian's Chromium driven by selenium.

:func:`check_page` skips the calling test, with the reason, where no browser is installed
(``apt-get install chromium chromium-driver``, ``pip install '.[test]'``)."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"

#: the flags that start Chromium here as root with no network (no sandbox, no background
#: connections, a fresh profile each time)
FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
)

#: (name, width, height, mobile) of the screens a page is checked on (CSS pixels; the phone
#: is emulated, as a window cannot be made that narrow)
WINDOWS = (("phone", 390, 844, True), ("desktop", 1280, 900, False))


def _driver(width: int, height: int, mobile: bool, profile: str):
    webdriver = pytest.importorskip(
        "selenium.webdriver", reason="selenium is not installed (pip install '.[test]')"
    )
    from selenium.webdriver.chrome.service import Service

    for path in (CHROMIUM, CHROMEDRIVER):
        if not os.access(path, os.X_OK):
            pytest.skip(f"no {path} (apt-get install chromium chromium-driver)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in (*FLAGS, f"--window-size={width},{height}", f"--user-data-dir={profile}"):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    if mobile:
        metrics = {"width": width, "height": height, "deviceScaleFactor": 2, "mobile": True}
        d.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", metrics)
    return d


def check_page(page: Path, shots: Path, figures: list[str]) -> list[Path]:
    """Open ``page`` in each of :data:`WINDOWS`; assert no console error, every image
    decoded (``naturalWidth > 0``, as many as ``figures``) and a page no wider than the
    screen (a wide table scrolls in its box); save a screenshot of each first screen.

    Returns
    -------
    list of Path
        The screenshots (also copied to ``$MGCOSIM_SCREENSHOTS`` if set).
    """
    assert page.is_file(), f"{page} was not written"
    shots.mkdir(parents=True, exist_ok=True)
    saved = []
    for name, width, height, mobile in WINDOWS:
        with tempfile.TemporaryDirectory() as profile:
            d = _driver(width, height, mobile, profile)
            try:
                d.get(page.resolve().as_uri())
                d.execute_async_script(
                    "const done = arguments[arguments.length - 1];"
                    "Promise.all([...document.images].map(i => i.decode().catch(() => 0)))"
                    ".then(() => done(0));"
                )
                errors = [e for e in d.get_log("browser") if e["level"] == "SEVERE"]
                assert not errors, errors
                widths = d.execute_script("return [...document.images].map(i => i.naturalWidth)")
                assert len(widths) == len(figures) and all(w > 0 for w in widths), widths
                scroll, inner = d.execute_script(
                    "return [document.documentElement.scrollWidth, window.innerWidth]"
                )
                assert inner == width, f"a {inner} px wide screen, not {width} px"
                assert scroll <= inner, f"the page is {scroll} px wide on a {inner} px screen"
                shot = shots / f"{page.stem}-{name}.png"
                assert d.save_screenshot(str(shot)), f"no screenshot written to {shot}"
            finally:
                d.quit()
        if os.environ.get("MGCOSIM_SCREENSHOTS"):
            dest = Path(os.environ["MGCOSIM_SCREENSHOTS"])
            dest.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(shot, dest / shot.name)
        print(f"screenshot: {shot}")
        saved.append(shot)
    return saved
