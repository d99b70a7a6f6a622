"""Headless Chromium for screenshots of the viewer pages (``reorient view --screenshot``) and for tests.

Only the browser is needed: Chromium's own ``--screenshot`` writes the PNG. The flags keep it
from reaching for the network (without the background-networking ones it waits on a closed
network) and opt in to software WebGL (SwiftShader), since headless machines have no GPU.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from ocp.errors import InputError, ReorientError

__all__ = ["CHROMIUM_FLAGS", "find_chromium", "find_chromedriver", "page_height", "screenshot"]

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-quic",
                  "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--hide-scrollbars", "--mute-audio")
_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """``$REORIENT_CHROMIUM``, else the first of chromium, chromium-browser, google-chrome on PATH."""
    given = os.environ.get("REORIENT_CHROMIUM")
    if given:
        return given if Path(given).is_file() else None
    for name in _NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


def find_chromedriver() -> str | None:
    """``$REORIENT_CHROMEDRIVER``, else chromedriver on PATH (Debian's ``chromium-driver``)."""
    given = os.environ.get("REORIENT_CHROMEDRIVER")
    if given:
        return given if Path(given).is_file() else None
    return shutil.which("chromedriver")


def _chromium(exe: str, page: Path, width: int, height: int, wait_ms: int, at_s: float | None,
              *action: str) -> subprocess.CompletedProcess:
    """One headless Chromium run on ``page`` in a ``width`` x ``height`` window, doing ``action``."""
    with tempfile.TemporaryDirectory(prefix="reorient-chromium-") as profile:
        cmd = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--window-size={width},{height}",
               f"--virtual-time-budget={wait_ms}", *action, page.as_uri() + ("" if at_s is None else f"#t={at_s:g}")]
        try:
            return subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        except subprocess.TimeoutExpired:
            raise ReorientError(f"Chromium did not finish with {page} within 120 s") from None


def page_height(page: str | Path, width: int = 1280, wait_ms: int = 8000, at_s: float | None = None) -> int | None:
    """The height (px) of a viewer page laid out ``width`` px wide, as its script measured it once drawn
    (``data-height`` on its body, read from the DOM Chromium dumps); None when it cannot be read."""
    exe = find_chromium()
    if exe is None:
        return None
    proc = _chromium(exe, Path(page).resolve(), width, 900, wait_ms, at_s, "--dump-dom")
    found = re.search(r'<body[^>]*\sdata-height="(\d+)"', proc.stdout)
    return int(found.group(1)) if proc.returncode == 0 and found else None


def screenshot(page: str | Path, png: str | Path, width: int = 1280, height: int | None = None, wait_ms: int = 8000,
               at_s: float | None = None) -> Path:
    """Render ``page`` in headless Chromium and write a ``width`` x ``height`` PNG of it.

    ``height`` None: the whole page (:func:`page_height`; 900 px when it cannot be measured), so
    that the picture ends with the page rather than in the middle of its summary table. ``at_s``
    opens a viewer page at that time of the plan (its address gets ``#t=...``). ``wait_ms`` is
    Chromium's virtual time budget: the page's scripts run that long (in virtual time, so usually
    faster) before the picture is taken.
    """
    exe = find_chromium()
    if exe is None:
        raise InputError("needs Chromium (apt-get install chromium, or set REORIENT_CHROMIUM)", field="--screenshot")
    page, png = Path(page).resolve(), Path(png).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    if height is None:
        height = page_height(page, width, wait_ms, at_s) or 900
    proc = _chromium(exe, page, width, height, wait_ms, at_s, f"--screenshot={png}")
    if proc.returncode != 0 or not png.is_file():
        last = (proc.stderr.strip().splitlines() or ["no message"])[-1]
        raise ReorientError(f"Chromium could not take the screenshot of {page} ({last})")
    return png
