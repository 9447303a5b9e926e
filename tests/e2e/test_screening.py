"""The connection and device check in the real Chromium: a participant on a network worse than the
protocol's thresholds (Chromium's own network emulation over the DevTools protocol) is refused with a clear
message and Prolific's way back, stored as screened out with the measured figures, and frees their
counterbalancing slot; a touch-only phone (mobile emulation: touch, no mouse, a small viewport) completes the
demo study by tapping alone where the protocol allows touch-only devices.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, expect
from sqlalchemy import select

from analysis.bots.bot import LIKERT_LABELS
from analysis.metrics import LIKERT_ITEMS
from backend.server.db.models import Episode, Participant, ParticipantStatus, Query, QueryStatus
from backend.server.settings import PROJECT_ROOT
from tests.e2e.conftest import VIEWPORT, LiveServer, serve

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

RETURN_URL = "https://app.prolific.com/submissions/complete?cc=SCREENED"
SCREENING = f"""
screening:
  max_round_trip_ms: 200
  min_throughput_mbit_s: 1
  min_viewport_width_px: 360
  min_viewport_height_px: 480
  allow_touch_only: true
  screened_out: {{prolific_redirect_url: "{RETURN_URL}"}}
"""
PHONE = {"width": 390, "height": 664}


def _prolific(pid: str) -> str:
    return f"PROLIFIC_PID={pid}&STUDY_ID=interject-demo&SESSION_ID={pid}-session"


@pytest.fixture(scope="module")
def screening_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """The demo study with a connection and device check that lets touch-only devices in."""
    folder = tmp_path_factory.mktemp("e2e-screening")
    protocol = folder / "demo-screened.yaml"
    demo = (PROJECT_ROOT / "study_protocols" / "demo.yaml").read_text(encoding="utf-8")
    protocol.write_text(demo + SCREENING, encoding="utf-8")
    with serve(folder, protocol) as server:
        yield server


def _participant(server: LiveServer, pid: str) -> Participant:
    with server.database.session() as session:
        participant = session.scalars(select(Participant).where(Participant.external_id == pid)).one()
        session.expunge(participant)
        return participant


def _heading(page: Page, text: str | re.Pattern[str], timeout: float = 5_000) -> None:
    expect(page.get_by_role("heading", level=1)).to_have_text(text, timeout=timeout)


def test_a_network_worse_than_the_thresholds_is_refused_and_frees_the_slot(
    screening_server: LiveServer, browser: Browser, screenshots: Path
):
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(f"{screening_server.url}/s/demo?{_prolific('e2e-slow')}")
    _heading(page, "Consent")
    # 400 ms added to every request and 0.5 Mbit/s down: both thresholds (200 ms, 1 Mbit/s) fail.
    devtools = context.new_cdp_session(page)
    devtools.send("Network.enable")
    devtools.send(
        "Network.emulateNetworkConditions",
        {"offline": False, "latency": 400, "downloadThroughput": 500_000 / 8, "uploadThroughput": 500_000 / 8},
    )
    page.get_by_role("button", name="Start the demo").click()
    _heading(page, "Sorry, this study cannot run here", timeout=60_000)
    reasons = page.locator(".screening-reasons li")
    expect(reasons).to_have_text(
        [
            "Your connection takes too long to answer.",
            "Your connection is too slow to show the drives smoothly.",
        ]
    )
    back = page.get_by_role("link", name="Return to Prolific")
    expect(back).to_have_attribute("href", RETURN_URL)
    page.screenshot(path=screenshots / "participant-10-screened-out.png")
    assert errors == []
    context.close()

    slow = _participant(screening_server, "e2e-slow")
    assert slow.status == ParticipantStatus.SCREENED_OUT
    assert slow.screening_failed == "round_trip,throughput"
    assert slow.screening_round_trip_ms is not None and slow.screening_round_trip_ms >= 400
    assert slow.screening_throughput_mbit_s is not None and 0 < slow.screening_throughput_mbit_s < 1
    assert (slow.screening_viewport_width_px, slow.screening_viewport_height_px) == (1280, 720)
    assert slow.screening_touch_only is False

    # The next participant, on a good (loopback) network, passes and takes the freed slot.
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    page.goto(f"{screening_server.url}/s/demo?{_prolific('e2e-fast')}")
    page.get_by_role("button", name="Start the demo").click()
    _heading(page, "Your driving preferences", timeout=30_000)
    context.close()
    fast = _participant(screening_server, "e2e-fast")
    assert fast.status == ParticipantStatus.ACTIVE and fast.screening_failed is None
    assert fast.screening_round_trip_ms is not None and fast.screening_round_trip_ms < 200
    assert fast.order_index == slow.order_index


def _tap_drive(page: Page, next_heading: str, screenshot: Path | None = None) -> int:
    """An episode page by touch: tap Start, then tap an option of every question until the next page shows
    (``screenshot``: where to keep a picture of the first question)."""
    page.get_by_role("button", name="Start the drive").tap()
    heading = page.get_by_role("heading", level=1)
    started = time.monotonic()
    taps = 0
    while (heading.text_content() or "") != next_heading:
        assert time.monotonic() - started < 150, "the drive did not end"
        side = ".option-left" if taps % 2 == 0 else ".option-right"
        option = page.locator(f".query:not([hidden]) {side}:not([disabled])")
        if option.count() > 0:
            expect(page.locator(".query:not([hidden])")).to_contain_text("Tap the option you prefer.")
            if screenshot is not None:
                page.screenshot(path=screenshot)
                screenshot = None
            option.tap()
            taps += 1
            expect(page.locator(".query")).to_be_hidden(timeout=30_000)
        page.wait_for_timeout(100)
    return taps


def test_a_touch_only_phone_completes_the_demo_by_tapping(
    screening_server: LiveServer, browser: Browser, screenshots: Path
):
    context = browser.new_context(viewport=PHONE, has_touch=True, is_mobile=True, device_scale_factor=2)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(f"{screening_server.url}/s/demo?{_prolific('e2e-phone')}")
    _heading(page, "Consent")
    assert page.evaluate("navigator.maxTouchPoints > 0 && !matchMedia('(any-pointer: fine)').matches")
    page.get_by_role("button", name="Start the demo").tap()

    _heading(page, "Your driving preferences", timeout=30_000)  # the check passed on its own
    page.get_by_text("Second lane from the right", exact=True).tap()
    page.get_by_label("What speed do you prefer?").fill("24")  # the phone's on-screen keyboard
    page.get_by_text("My preferred lane", exact=True).tap()
    page.get_by_role("button", name="Continue").tap()

    taps = 0
    for label in ("Car A", "Car B", "Car C"):
        _heading(page, f"{label}: drive 1 of 1")
        shot = screenshots / "participant-13-phone-question.png" if label == "Car A" else None
        taps += _tap_drive(page, f"About this car: {label}", shot)
        for item in LIKERT_ITEMS:
            page.locator(f'[data-item="{item}"]').get_by_text(LIKERT_LABELS[5], exact=True).tap()
        if label == "Car A":
            page.screenshot(path=screenshots / "participant-11-phone-survey.png")
        page.get_by_role("button", name="Continue").tap()

    _heading(page, "One last question")
    page.get_by_role("button", name="Continue").tap()
    _heading(page, "Done")
    expect(page.get_by_test_id("completion-code")).to_have_text("DEMO")
    page.screenshot(path=screenshots / "participant-12-phone-debrief.png")
    assert errors == []
    context.close()

    phone = _participant(screening_server, "e2e-phone")
    assert phone.status == ParticipantStatus.COMPLETED
    assert phone.screening_touch_only is True and phone.screening_failed is None
    assert (phone.screening_viewport_width_px, phone.screening_viewport_height_px) == (390, 664)
    with screening_server.database.session() as session:
        episodes = session.scalars(select(Episode).where(Episode.participant_id == phone.id)).all()
        answered = session.scalars(
            select(Query)
            .join(Episode, Episode.id == Query.episode_id)
            .where(Episode.participant_id == phone.id, Query.status == QueryStatus.ANSWERED)
        ).all()
    assert sorted(episode.status.value for episode in episodes) == ["completed"] * 3
    assert len(answered) == taps
