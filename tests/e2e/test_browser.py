"""The browser side end to end: a participant goes through the demo protocol in Chromium, driving each
car live over the episode WebSocket and answering its questions with the arrow keys; then the researcher
dashboard shows it and hands out the exports. Everything is real: the server process with its simulation
worker (the server tests' seeded development network as the driving model), its SQLite database, the built
frontend, the browser.
"""

from __future__ import annotations

import re
import time
import zipfile
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Browser, Page, expect
from sqlalchemy import select

from analysis.bots.bot import LIKERT_LABELS
from analysis.metrics import LIKERT_ITEMS
from backend.server.db.models import Episode, Participant, Query, QueryStatus, SurveyAnswer
from tests.e2e.conftest import ADMIN_TOKEN, VIEWPORT, LiveServer

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

PROLIFIC = "PROLIFIC_PID=e2e-participant-1&STUDY_ID=interject-demo&SESSION_ID=e2e-session-1"


def _heading(page: Page, text: str | re.Pattern[str]) -> None:
    expect(page.get_by_role("heading", level=1)).to_have_text(text)


def _step(page: Page, number: int, total: int) -> None:
    expect(page.locator(".progress-label")).to_have_text(f"Step {number} of {total}")


def _stored_answers(server: LiveServer, external_id: str) -> dict[tuple[str, str], float | str | None]:
    assert server.database is not None
    with server.database.session() as session:
        rows = session.execute(
            select(SurveyAnswer.page_id, SurveyAnswer.item_id, SurveyAnswer.value_number, SurveyAnswer.value_text)
            .join(Participant, Participant.id == SurveyAnswer.participant_id)
            .where(Participant.external_id == external_id)
        ).all()
    return {(page, item): number if number is not None else text for page, item, number, text in rows}


def _canvas_drawn(page: Page, selector: str) -> bool:
    """Whether the canvas shows a picture: the drive's road is grey, the blank canvas transparent."""
    return page.locator(selector).evaluate(
        """canvas => {
            const data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
            for (let i = 3; i < data.length; i += 4 * 97) if (data[i] !== 0) return true;
            return false;
        }"""
    )


def _time_left(page: Page) -> int:
    text = page.locator(".drive-time").text_content() or ""
    match = re.fullmatch(r"Time left: (\d+) s", text)
    assert match, text
    return int(match.group(1))


def _drive(page: Page, next_heading: str, screenshots: Path | None, *, reload_after_s: float | None = None) -> int:
    """An episode page: Start, the countdown, then the live drive, answering every question by keyboard
    (alternating sides) until the next page shows; optionally reloading the page mid-drive. Returns the
    number of answers."""
    expect(page.locator(".episode-facts")).to_contain_text("20 seconds")
    page.get_by_role("button", name="Start the drive").click()
    countdown = page.get_by_role("timer")
    expect(countdown).to_be_visible()
    expect(countdown.locator(".countdown-number")).to_have_text(re.compile(r"^[1-3]$"))
    if screenshots is not None:
        page.screenshot(path=screenshots / "participant-04-countdown.png")
    expect(countdown).to_be_hidden(timeout=10_000)
    started = time.monotonic()
    answers = 0
    reloaded = reload_after_s is None
    heading = page.get_by_role("heading", level=1)
    options = page.locator(".query:not([hidden]) .option-left:not([disabled])")
    while (heading.text_content() or "") != next_heading:
        assert time.monotonic() - started < 150, "the drive did not end"
        if options.count() > 0:
            if answers == 0 and screenshots is not None:
                assert _canvas_drawn(page, ".option-left .preview-canvas")
                page.screenshot(path=screenshots / "participant-05-question.png")
            answers += 1
            page.keyboard.press("ArrowLeft" if answers % 2 else "ArrowRight")
            expect(page.locator(".query")).to_be_hidden(timeout=30_000)
        elif not reloaded and time.monotonic() - started > reload_after_s and _time_left(page) < 18:
            before = _time_left(page)
            page.reload()
            reloaded = True
            # Resumed where the server left it: driving again without Start or countdown, time left carried on.
            # A loaded machine's server has taken over 4 s to answer a new connection: wait up to 30 s.
            expect(page.locator(".drive-state, .query:not([hidden])").first).to_be_visible(timeout=30_000)
            expect(page.locator(".drive-state")).to_have_text(
                re.compile("^(Driving|The car is asking)"), timeout=30_000
            )
            expect(page.get_by_role("button", name="Start the drive")).to_be_hidden()
            assert _time_left(page) <= before
        elif screenshots is not None and answers > 0 and _time_left(page) < 15:
            assert _canvas_drawn(page, ".drive-canvas")
            page.screenshot(path=screenshots / "participant-06-driving.png")
            screenshots = None
        page.wait_for_timeout(100)
    return answers


def _rate_block(page: Page, label: str, points: list[int]) -> None:
    _heading(page, f"About this car: {label}")
    for item, point in zip(LIKERT_ITEMS, points, strict=True):
        page.locator(f'[data-item="{item}"]').get_by_text(
            LIKERT_LABELS[point - 1],
            exact=True,
        ).click()
    page.get_by_role("button", name="Continue").click()


def test_participant_completes_the_demo_protocol(live_server: LiveServer, browser: Browser, screenshots: Path):
    # About a minute, on purpose: a participant plays the whole demo protocol in real time in a real browser
    # (every page, every drive streamed at 15 Hz, every question answered), which nothing shorter shows.
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))

    # Entry from a Prolific link; consent by keyboard, with a visible focus ring.
    page.goto(f"{live_server.url}/s/demo?{PROLIFIC}")
    _heading(page, "Consent")
    _step(page, 1, 10)
    page.screenshot(path=screenshots / "participant-01-consent.png")
    page.keyboard.press("Tab")
    agree = page.get_by_role("button", name="Start the demo")
    expect(agree).to_be_focused()
    assert agree.evaluate("element => getComputedStyle(element).outlineStyle") == "solid"
    page.keyboard.press("Enter")

    # Pre-survey: required answers and the speed range are enforced in the page.
    _heading(page, "Your driving preferences")
    _step(page, 2, 10)
    page.get_by_role("button", name="Continue").click()
    expect(page.locator(".form-summary")).to_have_text("3 answers need your attention.")
    expect(page.locator('[data-item="preferred_lane"] .field-error')).to_have_text("Please answer this question.")
    page.get_by_label("Second lane from the right").check()
    page.get_by_label("What speed do you prefer?").fill("35")
    page.get_by_label("My preferred speed").check()
    page.get_by_role("button", name="Continue").click()
    expect(page.locator('[data-item="preferred_speed_m_s"] .field-error')).to_have_text(
        "Enter a number from 20 to 30 m/s."
    )
    expect(page.get_by_label("What speed do you prefer?")).to_be_focused()
    page.screenshot(path=screenshots / "participant-02-pre-survey-errors.png", full_page=True)
    page.get_by_label("What speed do you prefer?").fill("26.5")
    page.get_by_role("button", name="Continue").click()

    # Block 1: the episode page (the stream's first picture behind it), the countdown, the drive.
    _heading(page, "Car A: drive 1 of 1")
    _step(page, 3, 10)
    expect(page.locator(".drive-state")).to_have_text("Connected. The drive starts after the countdown.")
    page.screenshot(path=screenshots / "participant-03-episode.png")
    answers = _drive(page, "About this car: Car A", screenshots)

    # The block survey; a reload resumes on it (the token is kept in sessionStorage).
    _heading(page, "About this car: Car A")
    page.reload()
    _heading(page, "About this car: Car A")
    _step(page, 4, 10)
    page.locator('[data-item="important_points"]').get_by_text("Agree", exact=True).click()
    page.get_by_role("button", name="Continue").click()
    expect(page.locator(".form-summary")).to_have_text("4 answers need your attention.")
    page.screenshot(path=screenshots / "participant-07-block-survey.png", full_page=True)
    _rate_block(page, "Car A", [6, 5, 5, 4, 6])

    # Car B's drive is reloaded half-way: it resumes where the server left it.
    for label, points, reload_after_s in [("Car B", [3, 3, 2, 2, 3], 3.0), ("Car C", [4, 4, 4, 4, 4], None)]:
        _heading(page, f"{label}: drive 1 of 1")
        answers += _drive(page, f"About this car: {label}", None, reload_after_s=reload_after_s)
        _rate_block(page, label, points)

    # The final survey (optional comment), then the debrief with the completion code.
    _heading(page, "One last question")
    _step(page, 9, 10)
    page.get_by_label("Any comments? (optional)").fill("The countdown was clear.")
    page.get_by_role("button", name="Continue").click()
    _heading(page, "Done")
    _step(page, 10, 10)
    expect(page.get_by_test_id("completion-code")).to_have_text("DEMO")
    page.screenshot(path=screenshots / "participant-08-debrief.png")
    assert errors == []
    context.close()

    stored = _stored_answers(live_server, "e2e-participant-1")
    assert stored[("pre-survey", "preferred_lane")] == "2"
    assert stored[("pre-survey", "preferred_speed_m_s")] == 26.5
    assert stored[("pre-survey", "priority")] == "speed"
    assert [stored[("block-1-survey", item)] for item in LIKERT_ITEMS] == [6, 5, 5, 4, 6]
    assert [stored[("block-2-survey", item)] for item in LIKERT_ITEMS] == [3, 3, 2, 2, 3]
    assert stored[("final-survey", "comments")] == "The countdown was clear."

    # Every drive is complete, and every question the browser answered is stored with its response time.
    with live_server.database.session() as session:
        participant = session.scalars(select(Participant).where(Participant.external_id == "e2e-participant-1")).one()
        episodes = session.scalars(select(Episode).where(Episode.participant_id == participant.id)).all()
        queries = session.scalars(
            select(Query).join(Episode, Episode.id == Query.episode_id).where(Episode.participant_id == participant.id)
        ).all()
    assert sorted(episode.status.value for episode in episodes) == ["completed"] * 3
    answered = [query for query in queries if query.status is QueryStatus.ANSWERED]
    assert len(answered) == answers
    assert all(query.response_time_ms is not None and query.response_time_ms > 0 for query in answered)


def test_dashboard_shows_studies_progress_and_exports(live_server: LiveServer, browser: Browser, screenshots: Path):
    # A participant who declines, so the dashboard has a drop-out-side row of its own to show.
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    page.goto(f"{live_server.url}/s/demo?PROLIFIC_PID=e2e-decliner&STUDY_ID=interject-demo&SESSION_ID=e2e-session-2")
    page.get_by_role("button", name="I do not agree").click()
    _heading(page, "Thank you")
    context.close()

    context = browser.new_context(viewport=VIEWPORT, accept_downloads=True)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(f"{live_server.url}/admin")
    _heading(page, "Researcher dashboard")
    page.get_by_label("Admin token").fill("not-the-token")
    page.get_by_role("button", name="Sign in").click()
    expect(page.get_by_role("alert")).to_have_text("That admin token was not accepted.")
    page.get_by_label("Admin token").fill(ADMIN_TOKEN)
    page.get_by_role("button", name="Sign in").click()

    studies = page.locator("table", has=page.locator("caption", has_text="Studies on this server"))
    expect(studies.locator("tbody tr")).to_have_count(1)
    expect(studies).to_contain_text("Interject demo")
    orders = page.locator("table", has=page.locator("caption", has_text="per condition order"))
    expect(orders.locator("tbody tr")).to_have_count(6)  # Williams square of 3 conditions: 2n rows
    participants = page.locator("table", has=page.locator("caption", has_text="Every participant"))
    decliner = participants.locator("tr", has_text="e2e-decliner")
    expect(decliner).to_contain_text("declined")
    expect(decliner).to_contain_text("Consent")
    conditions = page.locator("table", has=page.locator("caption", has_text="Conditions, questions asked"))
    expect(conditions.locator("tbody tr")).to_have_count(3)
    page.screenshot(path=screenshots / "dashboard-01-overview.png")
    page.screenshot(path=screenshots / "dashboard-02-full.png", full_page=True)

    with page.expect_download() as download:
        page.get_by_role("button", name="Download participants as CSV").click()
    assert download.value.suggested_filename == "demo-participants.csv"
    csv_text = Path(download.value.path()).read_text(encoding="utf-8")
    assert csv_text.splitlines()[0].startswith('"study_slug","protocol_sha256"')
    assert "e2e-decliner" in csv_text

    with page.expect_download() as download:
        page.get_by_role("button", name="Download queries as Parquet").click()
    assert download.value.suggested_filename == "demo-queries.parquet"
    assert Path(download.value.path()).read_bytes()[:4] == b"PAR1"

    with page.expect_download() as download:
        page.get_by_role("button", name=re.compile("^Download every table")).click()
    assert download.value.suggested_filename == "demo-export.zip"
    with zipfile.ZipFile(download.value.path()) as bundle:
        assert any(name.endswith("participants.csv") for name in bundle.namelist())

    with page.expect_download() as download:
        page.get_by_role("button", name="Download the data dictionary as JSON").click()
    assert download.value.suggested_filename == "data-dictionary.json"
    assert '"tables"' in Path(download.value.path()).read_text(encoding="utf-8")

    page.locator("summary", has_text="queries").click()
    expect(page.locator("table", has=page.locator("caption", has_text="Columns of queries"))).to_be_visible()
    page.get_by_label("How many links").fill("2")
    page.get_by_role("button", name="Create one-time links").click()
    expect(page.locator(".new-links li")).to_have_count(2)
    expect(page.locator(".new-links li").first).to_contain_text(f"{live_server.url}/s/demo#code=")
    page.screenshot(path=screenshots / "dashboard-03-links-and-dictionary.png", full_page=True)

    page.get_by_label("How many links").fill("1")
    page.locator("#link-pilot").check()
    page.get_by_role("button", name="Create one-time links").click()
    expect(page.locator(".new-links li")).to_have_count(1)
    pilot_url = page.locator(".new-links li").first.inner_text()
    pilot = context.new_page()
    pilot.goto(pilot_url)
    _heading(pilot, "Consent")
    pilot.close()
    page.reload()
    pilots = page.locator("table", has=page.locator("caption", has_text="Pilot participants"))
    expect(pilots.locator("tbody tr")).to_have_count(1)
    expect(participants.locator("tbody tr", has_text="link")).to_have_count(0)  # the pilot is not listed twice

    _heading(page, "Researcher dashboard")  # the token was kept in this tab over the reload
    expect(page.get_by_role("button", name="Sign out")).to_be_visible()
    assert errors == []
    context.close()


def test_a_link_code_leaves_the_address_bar_and_the_policy_blocks_nothing(live_server: LiveServer, browser: Browser):
    """The app runs under the server's Content-Security-Policy without a violation, and a one-time link's code
    is gone from the address bar (and the history entry) once the participant is in."""
    created = httpx.post(
        f"{live_server.url}/api/v1/admin/studies/demo/links",
        json={"count": 1},
        headers={"Authorization": f"Bearer {ADMIN_TOKEN}"},
    )
    link = created.json()["links"][0]
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    console: list[str] = []
    page.on("console", lambda message: console.append(message.text))
    page.goto(link["url"])
    _heading(page, "Consent")
    assert link["code"] not in page.url and page.url.endswith("/s/demo")
    page.reload()  # the token kept in the tab resumes the participant without the code
    _heading(page, "Consent")
    assert not [text for text in console if "Content Security Policy" in text], console
    context.close()
