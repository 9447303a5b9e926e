"""The dashboard's replay and live view in Chromium: a drive streamed by a real server is opened from the
Drives table, its frames play on the canvas and its questions stand on the timeline under it; a running
drive is watched live while the participant goes on."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from playwright.sync_api import Browser, Page, expect

from tests.e2e.conftest import ADMIN_TOKEN, VIEWPORT, LiveServer, serve
from tests.protocols import small_protocol
from tests.server.stream_client import Drive, drive, lower_action

pytestmark = pytest.mark.e2e

STUDY = small_protocol(
    "replay",
    ["{id: cond_alpha, method: random, p: 0.6}"],
    "{per_condition: 2, duration_s: 3, seeds: [6, 7], countdown_s: 0}",
    "hypotheses: {count: 20, seed: 2}\n",
)
WAIT_S = 60


@pytest.fixture(scope="module")
def replay_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    folder = tmp_path_factory.mktemp("e2e-replay")
    protocol = folder / "protocol.yaml"
    protocol.write_text(STUDY, encoding="utf-8")
    with serve(folder, protocol) as server:
        yield server


def _participant(server: LiveServer) -> tuple[str, str]:
    """A new participant past consent: (token, their first drive's episode id)."""
    with httpx.Client(base_url=server.url, timeout=30) as client:
        token = client.post("/api/v1/studies/replay/entries", json={}).json()["token"]
        headers = {"Authorization": f"Bearer {token}"}
        client.post("/api/v1/participant/consent", json={"agree": True}, headers=headers).raise_for_status()
        state = client.get("/api/v1/participant/state", headers=headers).json()
    page = next(p for p in state["pages"] if p["id"] == state["current_page_id"])
    return token, page["episode_id"]


def _ws_url(server: LiveServer) -> str:
    return server.url.replace("http://", "ws://")


def _sign_in(page: Page, server: LiveServer) -> None:
    page.goto(f"{server.url}/admin")
    page.get_by_label("Admin token").fill(ADMIN_TOKEN)
    page.get_by_role("button", name="Sign in").click()
    expect(page.get_by_role("heading", name="Drives")).to_be_visible()


def _drawn(page: Page, selector: str) -> bool:
    """Whether the canvas holds a picture (more than one colour), not just its blank size."""
    return page.eval_on_selector(
        selector,
        """canvas => {
            const data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
            for (let i = 4; i < data.length; i += 4) if (data[i] !== data[0] || data[i + 1] !== data[1]) return true;
            return false;
        }""",
    )


def test_a_finished_drive_replays_on_the_dashboard_with_its_questions(
    replay_server: LiveServer, browser: Browser, screenshots: Path
):
    token, episode_id = _participant(replay_server)
    streamed = drive(_ws_url(replay_server), episode_id, token)
    assert streamed.end is not None and streamed.answers, "the drive must end and ask at least once"
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    _sign_in(page, replay_server)
    drives = page.locator("table", has=page.locator("caption", has_text="Every started drive"))
    expect(drives.locator("tr", has_text=episode_id)).to_contain_text("completed")
    page.get_by_role("button", name=f"Replay drive {episode_id}").click()
    player = page.locator("#replay")
    frames = 1 + len(streamed.live_images)
    expect(player).to_contain_text(f"{frames} frames", timeout=WAIT_S * 1000)
    canvas = player.locator("canvas")
    expect(canvas).to_have_attribute("data-frame", "0")
    assert _drawn(page, "#replay canvas")
    assert canvas.evaluate("c => [c.width, c.height]") == [600, 150]
    # the timeline: one row and one marker per question, with both options, the answer and its time
    rows = player.locator("table.replay-queries tbody tr")
    expect(rows).to_have_count(len(streamed.answers))
    expect(player.locator(".replay-marker")).to_have_count(len(streamed.answers))
    first = streamed.answers[0]
    row = player.locator(f"tr[data-query='{first['query_id']}']")
    expect(row).to_contain_text(f"{first['side']}:")
    expect(row).to_contain_text(" s")
    player.get_by_role("button", name="Play", exact=True).click()
    expect(canvas).to_have_attribute("data-frame", str(frames - 1), timeout=WAIT_S * 1000)
    expect(player.get_by_role("button", name="Play", exact=True)).to_be_visible()  # stopped at the end
    step = int(first["query_id"][1:].split("-")[0])
    row.get_by_role("button", name=f"Show question {first['query_id']}").click()
    expected = 0 if step == 0 else 15 * step  # the last live frame of the step before: 1 + 15 * step - 1
    expect(canvas).to_have_attribute("data-frame", str(expected))
    expect(player.locator(".replay-clock")).to_contain_text(f"question {first['query_id']} on screen")
    page.screenshot(path=screenshots / "dashboard-03-replay.png", full_page=True)
    assert errors == []
    context.close()


def test_a_running_drive_is_watched_live_while_the_participant_goes_on(
    replay_server: LiveServer, browser: Browser, screenshots: Path
):
    token, episode_id = _participant(replay_server)
    asked, watched = threading.Event(), threading.Event()

    def choose(query: dict[str, Any]) -> str:
        asked.set()
        assert watched.wait(WAIT_S), "the dashboard never showed the drive"
        return lower_action(query)

    result: list[Drive] = []
    participant = threading.Thread(
        target=lambda: result.append(drive(_ws_url(replay_server), episode_id, token, choose))
    )
    participant.start()
    context = browser.new_context(viewport=VIEWPORT)
    try:
        assert asked.wait(WAIT_S), "the drive asked nothing"
        page = context.new_page()
        _sign_in(page, replay_server)
        drives = page.locator("table", has=page.locator("caption", has_text="Every started drive"))
        expect(drives.locator("tr", has_text=episode_id)).to_contain_text("running here")
        page.get_by_role("button", name=f"Watch drive {episode_id} live").click()
        view = page.locator("#watch")
        expect(view.locator("canvas")).to_have_attribute("data-frames", "1", timeout=WAIT_S * 1000)  # the picture now
        assert _drawn(page, "#watch canvas")
        watched.set()
        expect(view).to_contain_text("Answered", timeout=WAIT_S * 1000)
        expect(view.get_by_role("status")).to_have_text("The drive has ended.", timeout=WAIT_S * 1000)
        expect(view).to_contain_text("End: time_up")
        assert int(view.locator("canvas").get_attribute("data-frames") or 0) > 1
        page.screenshot(path=screenshots / "dashboard-04-watch.png", full_page=True)
    finally:
        watched.set()
        participant.join(WAIT_S)
        context.close()
    (streamed,) = result
    assert streamed.end is not None and streamed.end["status"] == "completed"
