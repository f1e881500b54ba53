"""Headless Chromium for the view's tests, benchmark and screenshots (optional).

Drives the system's Chromium (Debian's ``chromium``, or ``$NESYRO_CHROMIUM``) through
Playwright's Python client; Playwright's own browser downloads are never used. The flags keep a
sandboxed CI machine quiet: no background networking, component updates or sync (their
connection attempts pile up on a closed network), a fresh profile per launch.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
)


class BrowserUnavailable(RuntimeError):
    """No Chromium or no Playwright client here; the message says which and how to get it."""


def chromium_path() -> str | None:
    env = os.environ.get("NESYRO_CHROMIUM")
    if env:
        return env if os.path.exists(env) else None
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        found = shutil.which(name)
        if found:
            return found
    return None


def why_unavailable() -> str | None:
    """None when a browser can be launched, else the reason (for a test's skip message)."""
    if chromium_path() is None:
        return "no Chromium found (apt-get install chromium, or set NESYRO_CHROMIUM)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the Playwright client is not installed (pip install playwright)"
    return None


@contextmanager
def chromium() -> Iterator[Any]:
    """A launched headless Chromium (a Playwright ``Browser``), closed on exit."""
    reason = why_unavailable()
    if reason:
        raise BrowserUnavailable(reason)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=chromium_path(), headless=True, args=list(FLAGS)
        )
        try:
            yield browser
        finally:
            browser.close()
