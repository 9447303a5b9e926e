"""One participant in headless Chromium (Playwright's sync API): enters an anonymous study, consents, drives
its first car and answers every question with the left arrow key after a short think, then hands back the
page's timing marks (frontend/src/drive/timings.ts). The network bench runs it through the shaping proxy
once per playout mode.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page

CHROMIUM = os.environ.get("INTERJECT_E2E_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-gpu", "--disable-component-update"]
VIEWPORT = {"width": 1280, "height": 720}
#: the localStorage key and value that make the drive view draw frames on arrival (frontend/src/drive/live.ts)
PLAYOUT_KEY = "interject.drive.playout"
PLAYOUT_MODES = ("arrival", "buffer")


def playout_script(mode: str) -> str:
    """An init script that sets the drive view's playout ``mode`` before the app runs."""
    if mode not in PLAYOUT_MODES:
        raise ValueError(f"unknown playout mode {mode!r}; choose from {', '.join(PLAYOUT_MODES)}")
    return f"window.localStorage.setItem({PLAYOUT_KEY!r}, {mode!r});"


def timing_marks(page: Page) -> list[dict[str, Any]]:
    """The page's timing ring, oldest first."""
    return page.evaluate("() => window.interjectDriveTimings ? window.interjectDriveTimings.entries() : []")


def drive_first_car(
    page: Page,
    study_url: str,
    *,
    think_ms: int = 400,
    timeout_s: float = 180,
    during: Callable[[Page], None] | None = None,
) -> int:
    """Enters at ``study_url`` (anonymous entry), consents, drives the first car to its end answering every
    question (left arrow) after ``think_ms``; ``during`` is called between polls. Returns the answers given."""
    from playwright.sync_api import expect

    page.goto(study_url, timeout=timeout_s * 1000)
    page.get_by_role("button", name="Start", exact=True).click(timeout=timeout_s * 1000)
    page.get_by_role("button", name="I agree to take part").click(timeout=timeout_s * 1000)
    start = page.get_by_role("button", name="Start the drive")
    start.click(timeout=timeout_s * 1000)
    expect(page.get_by_role("timer")).to_be_hidden(timeout=timeout_s * 1000)
    heading = page.get_by_role("heading", level=1)
    first = heading.text_content() or ""
    options = page.locator(".query:not([hidden]) .option-left:not([disabled])")
    answers = 0
    started = time.monotonic()
    while (heading.text_content() or "") == first:
        if time.monotonic() - started > timeout_s:
            raise TimeoutError(f"the drive did not end within {timeout_s:g} s")
        if options.count() > 0:
            page.wait_for_timeout(think_ms)
            if options.count() > 0:
                page.keyboard.press("ArrowLeft")
                answers += 1
        if during is not None:
            during(page)
        page.wait_for_timeout(50)
    return answers


def launch(playwright: Any) -> Browser:
    """Headless system Chromium (Playwright's own browser download is not used)."""
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
