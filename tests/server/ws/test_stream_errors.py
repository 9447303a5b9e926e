"""Bad input on the episode WebSocket: every case gets a close code with a reason (or, mid-drive, an error
message) and leaves the stored data as it was. Also the query timeout policy."""

from __future__ import annotations

import contextlib
import json
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from sqlalchemy import func, select
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection

from backend.server.db.models import Decision, EgoFrame, Query, QueryStatus
from backend.server.ws.messages import FrameHeader, FrameKind
from tests.protocols import small_protocol
from tests.server.live import LiveServer
from tests.server.stream_client import drive, lower_action, open_stream
from tests.server.ws.test_stream import _enter, _server, _stored_answers

pytestmark = pytest.mark.slow

ERRORS_STUDY = small_protocol(
    "errors",
    ["{id: cond_alpha, method: random, p: 0.6}"],
    "{per_condition: 2, duration_s: 3, seeds: [6, 7], countdown_s: 0}",
)


@pytest.fixture
def server(tmp_path: Path, dev_model_dir: Path) -> Iterator[LiveServer]:
    live = _server(
        tmp_path, f"sqlite:///{tmp_path / 'db.sqlite3'}", dev_model_dir, ERRORS_STUDY, INTERJECT_WS_AUTH_TIMEOUT_S="1"
    )
    live.start()
    yield live
    live.stop()


def _closed(ws: ClientConnection) -> tuple[int, str]:
    """Read until the server closes; return its close code and reason."""
    received = None
    try:
        while True:
            ws.recv(timeout=30)
    except ConnectionClosed as closed:
        received = closed.rcvd
    if received is None:
        raise AssertionError("the server dropped the connection without a close frame")
    return received.code, received.reason


def _refused(server: LiveServer, episode_id: str, first: str | bytes | None) -> tuple[int, str]:
    with open_stream(server.ws_url, episode_id, None) as ws:
        if first is not None:
            with contextlib.suppress(ConnectionClosed):  # the server may refuse before reading it
                ws.send(first)
        return _closed(ws)


def _after_hello(server: LiveServer, episode_id: str, token: str, message: str | bytes) -> tuple[int, str]:
    with open_stream(server.ws_url, episode_id, token) as ws:
        assert json.loads(ws.recv(timeout=30))["type"] == "hello"
        ws.send(message)
        return _closed(ws)


def _stored(server: LiveServer) -> tuple[int, int, int]:
    with server.database.session() as session:
        return tuple(session.scalar(select(func.count()).select_from(table)) for table in (Decision, Query, EgoFrame))


def test_refused_connections_and_messages_close_with_a_code_and_reason(server: LiveServer):
    token, page = _enter(server, "errors")
    other_token, other_page = _enter(server, "errors")
    episode = page["episode_id"]
    auth = json.dumps({"type": "auth", "token": token})
    cases = [
        (_refused(server, episode, None), 4408, "auth_timeout"),
        (_refused(server, episode, json.dumps({"type": "start"})), 4401, "missing_token"),
        (_refused(server, episode, json.dumps({"type": "auth", "token": "forged"})), 4401, "unknown_token"),
        (_refused(server, other_page["episode_id"], auth), 4404, "episode_not_found"),
        (_refused(server, "not-an-episode", auth), 4404, "episode_not_found"),
        (_refused(server, episode, b"\x00\x01"), 4400, "binary_message"),
        (_refused(server, episode, "{not json"), 4400, "malformed_message"),
        (_after_hello(server, episode, token, '{"type": "answer", "query_id": "q0-0"'), 4400, "malformed_message"),
        (
            _after_hello(server, episode, token, json.dumps({"type": "event", "x": "y" * 20_000})),
            4413,
            "message_too_large",
        ),
        (_after_hello(server, episode, token, b"frame"), 4400, "binary_message"),
        (
            _after_hello(
                server,
                episode,
                token,
                json.dumps(
                    {"type": "answer", "query_id": "q0-0", "side": "middle", "shown_at_ms": 1, "answered_at_ms": 2}
                ),
            ),
            4422,
            "invalid_message",
        ),
    ]
    with httpx.Client(base_url=server.url) as client:
        state = client.get("/api/v1/participant/state", headers={"Authorization": f"Bearer {token}"}).json()
    later = next(p for p in state["pages"] if p["id"] == "block-1-episode-2")
    cases.append((_refused(server, later["episode_id"], auth), 4409, "page_not_current"))
    for index, ((code, reason), expected_code, expected_reason) in enumerate(cases):
        assert (code, reason.split(":")[0]) == (expected_code, expected_reason), (index, code, reason)
        assert len(reason) > len(expected_reason) + 2, index  # a detail follows the code
    with open_stream(server.ws_url, episode, token) as ws:  # above the transport limit: the socket layer refuses
        ws.recv(timeout=30)
        ws.send("x" * 100_000)
        assert _closed(ws)[0] == 1009
    assert _stored(server)[1:] == (0, 0)  # no query, no ego frame stored: nothing ran
    assert other_token


def test_bad_answers_mid_drive_get_error_messages_and_change_nothing(server: LiveServer):
    token, page = _enter(server, "errors")
    episode = page["episode_id"]
    replies: list[dict] = []
    answered: Counter = Counter()
    previews: Counter = Counter()
    pending: dict | None = None
    with open_stream(server.ws_url, episode, token) as ws:
        first_bad_round = True
        while True:
            try:
                message = ws.recv(timeout=60)
            except ConnectionClosed:
                break
            if isinstance(message, bytes):
                header, _ = FrameHeader.unpack(message)
                if header.kind in (FrameKind.PREVIEW_LEFT, FrameKind.PREVIEW_RIGHT):
                    previews[(header.step, header.sub)] += 1
                if pending is None or previews[_step_sub(pending)] < 30:
                    continue
                query, pending = pending, None
                side = lower_action(query)
                answer = {"type": "answer", "query_id": query["query_id"], "side": side}
                answer |= {"shown_at_ms": 1000.0, "answered_at_ms": 1400.0}
                if first_bad_round:
                    time.sleep(0.5)  # the browser's 400 ms must fit in the server's own interval to be kept
                ws.send(json.dumps(answer))
                answered[(episode, query["query_id"], side)] += 1
                if first_bad_round:
                    first_bad_round = False
                    other = "right" if side == "left" else "left"
                    ws.send(json.dumps(answer))  # a resend: acknowledged as a duplicate
                    ws.send(json.dumps({**answer, "side": other}))  # a change of mind: refused
                    ws.send(json.dumps({**answer, "query_id": "q99-0"}))  # no such question
                    ws.send(json.dumps({**answer, "answered_at_ms": 10.0}))  # answered before shown
                    ws.send(json.dumps({"type": "auth", "token": token}))  # already authenticated
                continue
            body = json.loads(message)
            replies.append(body)
            if body["type"] == "hello":
                ws.send(json.dumps({"type": "start"}))
            elif body["type"] == "query":
                pending = body
    kinds = [(r["type"], r.get("duplicate"), r.get("error")) for r in replies if r["type"] in ("answer_ack", "error")]
    assert kinds[:6] == [
        ("answer_ack", False, None),
        ("answer_ack", True, None),
        ("error", None, "already_answered"),
        ("error", None, "query_not_open"),
        ("error", None, "invalid_message"),
        ("error", None, "already_authenticated"),
    ]
    assert replies[-1]["type"] == "episode_end"
    assert _stored_answers(server) == answered
    with server.database.session() as session:
        first = session.scalars(select(Query).order_by(Query.id)).first()
        first_id = next(key[1] for key in answered)
        assert (first.response_time_ms, first.idempotency_key) == (400.0, first_id)
    code, reason = _refused(server, episode, json.dumps({"type": "auth", "token": token}))
    assert (code, reason.split(":")[0]) == (4409, "episode_ended")


def _step_sub(query: dict) -> tuple[int, int]:
    step, sub = query["query_id"][1:].split("-")
    return int(step), int(sub)


@pytest.mark.parametrize("policy", ["act", "abandon_episode"])
def test_unanswered_questions_time_out_by_the_protocol(tmp_path: Path, dev_model_dir: Path, policy: str):
    text = ERRORS_STUDY + f"query_timeout: {{timeout_s: 0.5, on_timeout: {policy}}}\n"
    live = _server(tmp_path, f"sqlite:///{tmp_path / 'db.sqlite3'}", dev_model_dir, text)
    live.start()
    try:
        token, page = _enter(live, "errors")
        started = time.monotonic()
        result = drive(live.ws_url, page["episode_id"], token, choose=lambda query: None)
        assert time.monotonic() - started < 60
        timeouts = [m for m in result.texts if m["type"] == "query_timeout"]
        assert timeouts
        with live.database.session() as session:
            queries = session.scalars(select(Query)).all()
            assert {q.status for q in queries} == {QueryStatus.TIMED_OUT}
            assert all(q.chosen_action is None and q.belief_after is None for q in queries)
        if policy == "act":
            assert result.end["status"] == "completed" and result.end["reason"] == "time_up"
            with live.database.session() as session:
                for query in queries:
                    asked = session.get_one(Decision, query.decision_id)
                    forced = session.scalars(
                        select(Decision).where(
                            Decision.episode_id == asked.episode_id,
                            Decision.step_index == asked.step_index,
                            Decision.sub_index == asked.sub_index + 1,
                        )
                    ).one()
                    assert forced.kind.value == "act"
        else:
            assert result.end["status"] == "abandoned" and result.end["reason"] == "query_timeout"
            assert result.end["next_page_id"] == "block-1-episode-2"
            assert len(timeouts) == 1
    finally:
        live.stop()
