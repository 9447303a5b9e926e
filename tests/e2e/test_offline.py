"""The network drops mid-drive in the real Chromium (offline mode), and comes back: the drive view says the
connection is lost, reconnects by itself, resumes the same drive and completes it, and every answer the
participant gave is stored exactly once (an answer given just as the network went is resent on the new
connection, and stored once whether or not the first send had arrived). It runs on plain loopback and again
through the shaping proxy with the poor network profile (backend/bench/netem: 250 +- 80 ms, 1% stalls,
1 Mbit/s), where the drive view plays from its buffer.
"""

from __future__ import annotations

import re
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from playwright.sync_api import Browser, BrowserContext, Page, expect
from sqlalchemy import select

from backend.bench.netem import ShapingProxy, profile
from backend.bench.netem.participant import timing_marks
from backend.server.db.models import ClientEvent, Decision, Episode, Query, QueryStatus
from tests.e2e.conftest import VIEWPORT, LiveServer, serve
from tests.protocols import small_protocol

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

OFFLINE_STUDY = small_protocol(
    "offline",
    ["{id: cond_alpha, method: random, p: 0.5}"],
    "{per_condition: 1, duration_s: 10, seeds: [6], countdown_s: 1}",
)


@pytest.fixture(scope="module")
def offline_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    folder = tmp_path_factory.mktemp("e2e-offline")
    protocol = folder / "offline.yaml"
    protocol.write_text(OFFLINE_STUDY, encoding="utf-8")
    with serve(folder, protocol) as server:
        yield server


@pytest.fixture(params=["loopback", "poor"])
def entry_url(request: pytest.FixtureRequest, offline_server: LiveServer) -> Iterator[str]:
    """The study's entry on plain loopback, or through the shaping proxy with the poor profile."""
    if request.param == "loopback":
        yield offline_server.url
        return
    port = int(offline_server.url.rsplit(":", 1)[1])
    with ShapingProxy(("127.0.0.1", port), profile(request.param), np.random.default_rng(18)) as proxy:
        yield proxy.url


def _time_left(page: Page) -> int:
    match = re.fullmatch(r"Time left: (\d+) s", page.locator(".drive-time").text_content() or "")
    assert match
    return int(match.group(1))


def _drop_and_restore(page: Page, context: BrowserContext, screenshots: Path) -> None:
    """Offline: the lost-connection state shows and stays while offline; back online: it reconnects."""
    context.set_offline(True)
    overlay = page.locator(".drive-overlay")
    expect(overlay).to_be_visible(timeout=5_000)
    expect(overlay).to_contain_text("Connection lost. Reconnecting")
    expect(page.locator(".drive-state")).to_contain_text("The connection to the car was lost")
    page.screenshot(path=screenshots / "participant-09-offline.png")
    page.wait_for_timeout(2_000)
    expect(overlay).to_be_visible()  # no connection comes up while the browser is offline
    context.set_offline(False)
    expect(overlay).to_be_hidden(timeout=30_000)


def test_a_dropped_network_mid_drive_reconnects_resumes_and_loses_no_answer(
    offline_server: LiveServer, entry_url: str, browser: Browser, screenshots: Path
):
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(f"{entry_url}/s/offline")
    page.get_by_role("button", name="Start", exact=True).click()
    page.get_by_role("button", name="I agree to take part").click()
    expect(page.get_by_role("heading", level=1)).to_have_text("Car A: drive 1 of 1")
    page.get_by_role("button", name="Start the drive").click()
    expect(page.get_by_role("timer")).to_be_hidden(timeout=10_000)
    # the first drive of a fresh server waits for its simulation worker: seconds on a busy machine
    expect(page.locator(".drive-speed")).to_have_text(re.compile(r"^Speed: \d+ m/s \(\d+ km/h\)$"), timeout=30_000)
    public_id = page.locator(".drive-host").get_attribute("data-episode")

    heading = page.get_by_role("heading", level=1)
    options = page.locator(".query:not([hidden]) .option-left:not([disabled])")
    pressed = 0
    dropped = False
    started = time.monotonic()
    while (heading.text_content() or "") != "About this car: Car A":
        assert time.monotonic() - started < 150, "the drive did not end"
        if options.count() > 0:
            page.keyboard.press("ArrowLeft")
            pressed += 1
            if not dropped:  # the network goes just as the answer leaves
                dropped = True
                _drop_and_restore(page, context, screenshots)
        elif not dropped and _time_left(page) <= 6:
            dropped = True
            _drop_and_restore(page, context, screenshots)
        page.wait_for_timeout(100)
    assert dropped

    # the drive view played from its buffer before the drop and again after the resumed connection
    frames = [mark for mark in timing_marks(page) if mark["kind"] == "frame"]
    assert frames and {mark["playout"] for mark in frames} == {"buffer"}
    assert len({mark["run"] for mark in frames}) >= 2

    page.locator('[data-item="drove_well"]').get_by_text("Agree", exact=True).click()
    page.get_by_role("button", name="Continue").click()
    expect(heading).not_to_have_text("About this car: Car A")
    assert errors == []
    context.close()

    with offline_server.database.session() as session:
        episode = session.scalars(select(Episode).where(Episode.public_id == public_id)).one()
        answered = session.execute(
            select(Decision.step_index, Decision.sub_index, Query.response_time_ms)
            .join(Query, Query.decision_id == Decision.id)
            .where(Query.episode_id == episode.id, Query.status == QueryStatus.ANSWERED)
        ).all()
        open_queries = session.scalars(
            select(Query).where(Query.episode_id == episode.id, Query.status != QueryStatus.ANSWERED)
        ).all()
        reconnects = session.scalars(
            select(ClientEvent).where(ClientEvent.kind == "reconnect", ClientEvent.episode_id == episode.id)
        ).all()
    assert episode.status.value == "completed"
    assert episode.attempts >= 2  # the drive was resumed on a second connection
    assert len(reconnects) >= 1
    assert open_queries == []
    per_query = Counter((step, sub) for step, sub, _ in answered)
    assert set(per_query.values()) <= {1}
    assert len(answered) == pressed  # every answer given is stored, once
    assert all(rt is not None and rt > 0 for _, _, rt in answered)
