"""Integration: a real ``interject serve`` process (uvicorn) on a loopback port, on SQLite and PostgreSQL.

Whole participants are driven over HTTP as browsers would; the database is then read directly: every
answer sent is stored exactly once. Bad requests get a clear 4xx and leave the stored data as it was.
"""

from __future__ import annotations

import json
import random
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest
from sqlalchemy import select

from backend.server.db.engine import Database
from backend.server.db.models import ClientEvent, Participant, SurveyAnswer
from backend.server.protocol import LoadedProtocol
from tests.server.conftest import SMALL_STUDY, admin_headers, bearer
from tests.server.live import LiveServer
from tests.server.walk import episode_finisher, walk_participant

pytestmark = pytest.mark.slow


@pytest.fixture
def live(tmp_path: Path, database_url: str, dev_model_dir: Path) -> Iterator[LiveServer]:
    protocol_file = tmp_path / "small.yaml"
    protocol_file.write_text(SMALL_STUDY, encoding="utf-8")
    server = LiveServer(protocol_file, database_url, tmp_path / "var", dev_model_dir, tmp_path / "server.log")
    server.start()
    try:
        yield server
    finally:
        server.stop()


def _stored_answers(database: Database) -> Counter[tuple[str, str, str, float | str | None]]:
    with database.session() as session:
        rows = session.execute(
            select(
                Participant.public_id,
                SurveyAnswer.page_id,
                SurveyAnswer.item_id,
                SurveyAnswer.value_number,
                SurveyAnswer.value_text,
            ).join(Participant, Participant.id == SurveyAnswer.participant_id)
        ).all()
    return Counter((pid, page, item, number if number is not None else text) for pid, page, item, number, text in rows)


def test_whole_participants_over_http_are_stored_exactly_once(live: LiveServer, small_protocol: LoadedProtocol):
    finish = episode_finisher(live.database)

    def one(index: int):
        with httpx.Client(base_url=live.url, timeout=30) as client:
            entry = {"prolific_pid": f"live{index}", "study_id": "STUDY1", "session_id": f"s{index}"}
            return walk_participant(client, "small", entry, finish, small_protocol.protocol, random.Random(index))

    with ThreadPoolExecutor(max_workers=3) as pool:
        walks = list(pool.map(one, range(6)))
    assert all(walk.final_state["status"] == "completed" for walk in walks)
    sent = Counter(
        (walk.participant_id, page, item, value)
        for walk in walks
        for page, answers in walk.answers.items()
        for item, value in answers.items()
    )
    assert _stored_answers(live.database) == sent
    assert set(sent.values()) == {1}
    with httpx.Client(base_url=live.url, headers=admin_headers()) as admin:
        detail = admin.get("/api/v1/admin/studies/small").json()
        assert [o["completed"] for o in detail["orders"]] == [1] * 6  # every order once
        exported = admin.get("/api/v1/admin/studies/small/export/survey_answers").text.splitlines()
        assert len(exported) == 1 + sum(sent.values())
    assert "researcher link" in live.log.read_text()


def test_bad_requests_get_clear_errors_and_leave_data_intact(live: LiveServer, small_protocol: LoadedProtocol):
    finish = episode_finisher(live.database)
    with httpx.Client(base_url=live.url, timeout=30) as client:
        done = walk_participant(
            client,
            "small",
            {"prolific_pid": "a", "study_id": "STUDY1"},
            finish,
            small_protocol.protocol,
            random.Random(0),
        )
        other = client.post("/api/v1/studies/small/entries", json={"prolific_pid": "b", "study_id": "STUDY1"}).json()
        headers = bearer(other["token"])
        client.post("/api/v1/participant/consent", json={"agree": True}, headers=headers).raise_for_status()
        client.post("/api/v1/participant/pages/instructions-1/ack", json={}, headers=headers).raise_for_status()
        before = _stored_answers(live.database)
        survey = "/api/v1/participant/surveys/pre-survey"
        json_headers = {**headers, "Content-Type": "application/json"}
        cases = [
            (client.post(survey, content=b'{"answers": {', headers=json_headers), 400, "malformed_json"),
            (client.post(survey, content=b"[1, 2]", headers=json_headers), 422, "invalid_input"),
            (
                client.post(survey, content=json.dumps({"answers": {"x": "y" * 70_000}}), headers=json_headers),
                413,
                "payload_too_large",
            ),
            (
                client.post(survey, content=(b"x" * 8192 for _ in range(10)), headers=json_headers),
                413,
                "payload_too_large",
            ),
            (
                client.post(survey, json={"answers": {"preferred_speed_m_s": 95, "priority": "lane"}}, headers=headers),
                422,
                "invalid_answers",
            ),
            (
                client.post(survey, json={"answers": {"preferred_speed_m_s": 25, "priority": "lane"}}),
                401,
                "missing_token",
            ),
            (
                client.post(
                    survey,
                    json={"answers": {"preferred_speed_m_s": 25, "priority": "lane"}},
                    headers=bearer("forged-token"),
                ),
                401,
                "unknown_token",
            ),
            (
                client.post(
                    "/api/v1/participant/surveys/pre-survey",
                    json={"answers": {"preferred_speed_m_s": 21, "priority": "speed"}},
                    headers=bearer(done.token),
                ),
                409,
                "already_answered",
            ),
            (client.get(f"/api/v1/participant/episodes/{done.episodes[0]}", headers=headers), 404, "episode_not_found"),
            (client.get("/api/v1/admin/studies"), 401, "missing_token"),
            (client.get("/api/v1/admin/studies", headers=bearer(other["token"])), 401, "unknown_token"),
            (
                client.post(
                    "/api/v1/participant/events",
                    json={"events": [{"event_id": "e", "kind": "explode"}]},
                    headers=headers,
                ),
                422,
                "invalid_input",
            ),
        ]
        for index, (response, status, error) in enumerate(cases):
            assert response.status_code == status, (index, response.text)
            body = response.json()
            assert body["error"] == error, (index, body)
            assert body["detail"], index
        assert _stored_answers(live.database) == before
        with live.database.session() as session:
            assert session.scalars(select(ClientEvent)).all() == []
        state = client.get("/api/v1/participant/state", headers=headers).json()
        assert state["current_page_id"] == "pre-survey"
