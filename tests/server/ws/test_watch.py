"""Watching a running drive from the dashboard against a real server: the watcher sees the participant's
frames while the drive goes on and ends with every answer stored once; nothing a watcher sends reaches
the drive; participant tokens cannot watch; a drive that is not running here says where it is."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import timedelta
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import update
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from backend.server.db.base import utcnow
from backend.server.db.models import Episode
from backend.server.ws.messages import FrameHeader, FrameKind
from tests.protocols import small_protocol
from tests.server.conftest import ADMIN_TOKEN
from tests.server.live import LiveServer
from tests.server.stream_client import Drive, drive, lower_action
from tests.server.ws.test_stream import _enter, _sent_answers, _server, _stored_answers

pytestmark = pytest.mark.slow

STUDY = small_protocol(
    "watch",
    ["{id: cond_alpha, method: random, p: 0.6}"],
    "{per_condition: 1, duration_s: 4, seeds: [6], countdown_s: 0}",
    "hypotheses: {count: 20, seed: 2}\n",
)
WAIT_S = 60


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, dev_model_dir: Path) -> Iterator[LiveServer]:
    tmp_path = tmp_path_factory.mktemp("watch")
    live = _server(tmp_path, f"sqlite:///{tmp_path / 'study.sqlite3'}", dev_model_dir, STUDY)
    live.start()
    yield live
    live.stop()


@contextmanager
def _watch(server: LiveServer, episode_id: str, token: str) -> Iterator[ClientConnection]:
    with connect(f"{server.ws_url}/api/v1/admin/episodes/{episode_id}/watch", max_size=2**22, open_timeout=30) as ws:
        ws.send(json.dumps({"type": "auth", "token": token}))
        yield ws


def _closed(ws: ClientConnection) -> tuple[int | None, str]:
    """Read until the server closes: (code, reason)."""
    try:
        while True:
            ws.recv(timeout=WAIT_S)
    except ConnectionClosed as closed:
        return (closed.rcvd.code, closed.rcvd.reason) if closed.rcvd else (None, "")


def _watch_to_the_end(
    ws: ClientConnection, episode_id: str, asked: list[dict[str, Any]], watching: threading.Event
) -> tuple[int | None, str, list[dict[str, Any]], list[tuple[tuple[int, int], bytes]]]:
    """Watch until closed, first trying to answer the open question and to start the drive: what it saw."""
    texts: list[dict[str, Any]] = []
    live: list[tuple[tuple[int, int], bytes]] = []
    first = json.loads(ws.recv(timeout=WAIT_S))
    assert first["type"] == "hello" and first["episode_id"] == episode_id
    # the watcher tries to answer the open question (if one is open now) the other way, and to start again
    query_id, other = "q0-0", "left"
    if asked:
        query_id, other = asked[0]["query_id"], "right" if lower_action(asked[0]) == "left" else "left"
    answer = {"type": "answer", "query_id": query_id, "side": other, "shown_at_ms": 1.0, "answered_at_ms": 2.0}
    ws.send(json.dumps(answer))
    ws.send(json.dumps({"type": "start"}))
    watching.set()
    code, reason = None, ""
    try:
        while True:
            message = ws.recv(timeout=WAIT_S)
            if isinstance(message, bytes):
                header, image = FrameHeader.unpack(message)
                if header.kind is FrameKind.LIVE:
                    live.append(((header.step, header.index), image))
            else:
                texts.append(json.loads(message))
    except ConnectionClosed as closed:
        code, reason = (closed.rcvd.code, closed.rcvd.reason) if closed.rcvd else (None, "")
    return code, reason, texts, live


def test_a_watcher_sees_the_drive_while_it_goes_on_and_can_change_nothing(server: LiveServer):
    token, page = _enter(server, "watch")
    episode_id = page["episode_id"]
    asked: list[dict[str, Any]] = []
    running, watching = threading.Event(), threading.Event()

    def choose(query: dict[str, Any]) -> str:
        asked.append(query)
        running.set()
        assert watching.wait(WAIT_S), "the watcher never got in"
        return lower_action(query)

    result: list[Drive] = []
    participant = threading.Thread(
        target=lambda: result.append(
            drive(server.ws_url, episode_id, token, choose, on_live_frame=lambda *_: running.set())
        )
    )
    participant.start()
    try:
        assert running.wait(WAIT_S), "the drive never started"
        # the first watcher never reads: it must hold nothing up
        with _watch(server, episode_id, ADMIN_TOKEN), _watch(server, episode_id, ADMIN_TOKEN) as ws:
            code, reason, texts, live = _watch_to_the_end(ws, episode_id, asked, watching)
    finally:
        watching.set()
        participant.join(WAIT_S)
    (streamed,) = result
    assert streamed.end is not None and streamed.end["status"] == "completed"
    assert code == 1000 and reason.startswith("episode_end")
    # the watcher's frames are the participant's, frame for frame, for the part of the drive it watched
    frames = dict(zip(streamed.live_frames, streamed.live_images, strict=True))
    assert len(live) >= 15 and all(frames[key] == image for key, image in live)
    assert [key for key, _ in live] == streamed.live_frames[-len(live) :]
    assert texts[-1] == streamed.end
    # the drive took only the participant's answers, each once; the watcher was told it is read-only
    assert asked and _stored_answers(server) == _sent_answers(episode_id, streamed)
    refusals = [text for text in texts if text["type"] == "error"]
    assert [text["error"] for text in refusals] == ["read_only", "read_only"]


def test_participant_tokens_cannot_watch_and_drives_not_running_here_say_where_they_are(server: LiveServer):
    token, page = _enter(server, "watch")
    episode_id = page["episode_id"]
    with _watch(server, episode_id, token) as ws:
        code, reason = _closed(ws)
    assert code == 4401 and reason.startswith("unknown_token")
    with _watch(server, episode_id, ADMIN_TOKEN) as ws:
        code, reason = _closed(ws)
    assert code == 4409 and reason.startswith("not_running")
    assert server.database is not None
    with server.database.session(write=True) as session:  # another instance of the deployment holds its lease
        session.execute(
            update(Episode)
            .where(Episode.public_id == episode_id)
            .values(
                lease_owner="elsewhere:1:abcd", lease_expires_at=utcnow() + timedelta(minutes=5), started_at=utcnow()
            )
        )
    with _watch(server, episode_id, ADMIN_TOKEN) as ws:
        code, reason = _closed(ws)
    assert code == 4409 and reason.startswith("other_instance")
    listed = httpx.get(
        f"{server.url}/api/v1/admin/studies/watch/episodes", headers={"Authorization": f"Bearer {ADMIN_TOKEN}"}
    ).json()
    assert [row["running_on"] for row in listed if row["episode_id"] == episode_id] == ["other_instance"]
    with _watch(server, "0" * 24, ADMIN_TOKEN) as ws:
        assert _closed(ws)[0] == 4404
