"""The participant API in process: the whole path, exactly-once storage, resumption, validation, secrecy."""

from __future__ import annotations

import random
from collections import Counter

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from backend.server.db.models import ClientEvent, Episode, Participant, ParticipantStatus, SurveyAnswer
from backend.server.protocol import LoadedProtocol
from tests.server.conftest import METHOD_WORDS, bearer
from tests.server.walk import episode_finisher, strings_in, walk_participant

ENTER = "/api/v1/studies/small/entries"


def enter(client: TestClient, **body: str) -> dict:
    response = client.post(ENTER, json=body)
    assert response.status_code == 200, response.text
    return response.json()


def count(app: FastAPI, model: type) -> int:
    with app.state.interject.db.session() as session:
        return session.scalar(select(func.count()).select_from(model))


def test_whole_path_stores_every_answer_once(client: TestClient, small_app: FastAPI, small_protocol: LoadedProtocol):
    finish = episode_finisher(small_app.state.interject.db)
    walk = walk_participant(
        client, "small", {"prolific_pid": "p1", "study_id": "STUDY1"}, finish, small_protocol.protocol, random.Random(1)
    )
    state = walk.final_state
    assert state["status"] == "completed"
    assert state["completion"] == {
        "message": small_protocol.protocol.completion.message,
        "code": "DONE-123",
        "redirect_url": "https://example.org/done?cc=DONE-123",
    }
    assert len(walk.episodes) == 1 + 3 * 2  # practice + 3 blocks x 2 episodes
    with small_app.state.interject.db.session() as session:
        rows = session.scalars(select(SurveyAnswer)).all()
        stored = Counter((row.page_id, row.item_id) for row in rows)
        participant = session.scalars(select(Participant)).one()
        assert participant.attention_check_passed is True
        assert participant.completed_at is not None
    sent = Counter((page, item) for page, answers in walk.answers.items() for item in answers)
    assert stored == sent
    assert set(stored.values()) == {1}
    for row in rows:
        value = walk.answers[row.page_id][row.item_id]
        assert (row.value_number if row.value_number is not None else row.value_text) == value


def test_block_labels_are_letters_and_no_response_names_a_method(client, small_app, small_protocol):
    finish = episode_finisher(small_app.state.interject.db)
    walk = walk_participant(
        client, "small", {"prolific_pid": "p2", "study_id": "STUDY1"}, finish, small_protocol.protocol, random.Random(2)
    )
    pages = walk.final_state["pages"]
    assert [p["block_label"] for p in pages if p["kind"] == "survey" and p["block_label"]] == [
        "Car A",
        "Car B",
        "Car C",
    ]
    for text in (s.lower() for body in walk.bodies for s in strings_in(body)):
        assert not any(word in text for word in METHOD_WORDS), text
    keys = {key for body in walk.bodies for key in strings_in(body)}
    assert not keys & {"method", "parameters", "condition_id", "beta", "repeat_rule", "seed", "c", "p", "threshold"}


def test_returning_participant_resumes_with_a_new_token(client: TestClient):
    first = enter(client, prolific_pid="p3", study_id="STUDY1", session_id="s1")
    old = bearer(first["token"])
    client.post("/api/v1/participant/consent", json={"agree": True}, headers=old).raise_for_status()
    again = enter(client, prolific_pid="p3", study_id="STUDY1", session_id="s2", resume_token=first["token"])
    assert again["resumed"] is True
    assert again["state"]["participant_id"] == first["state"]["participant_id"]
    assert again["state"]["current_page_id"] == "instructions-1"
    replaced = client.get("/api/v1/participant/state", headers=old)
    assert replaced.status_code == 401
    assert replaced.json()["error"] == "unknown_token"
    assert client.get("/api/v1/participant/state", headers=bearer(again["token"])).status_code == 200


def test_completed_participant_cannot_start_again(client, small_app, small_protocol):
    finish = episode_finisher(small_app.state.interject.db)
    entry = {"prolific_pid": "p4", "study_id": "STUDY1"}
    walk_participant(client, "small", entry, finish, small_protocol.protocol, random.Random(4))
    response = client.post(ENTER, json=entry)
    assert response.status_code == 409
    assert response.json()["error"] == "already_completed"


def test_declined_consent_ends_the_study(client: TestClient, small_app: FastAPI):
    entry = enter(client, prolific_pid="p5", study_id="STUDY1")
    headers = bearer(entry["token"])
    state = client.post("/api/v1/participant/consent", json={"agree": False}, headers=headers).json()
    assert state["status"] == "declined"
    assert state["declined_message"]
    blocked = client.post("/api/v1/participant/pages/instructions-1/ack", json={}, headers=headers)
    assert blocked.status_code == 409
    assert blocked.json()["error"] == "consent_declined"
    assert client.post(ENTER, json={"prolific_pid": "p5", "study_id": "STUDY1"}).status_code == 409
    assert count(small_app, SurveyAnswer) == 0


def test_one_time_links_admit_one_participant_each(client: TestClient):
    links = client.post("/api/v1/admin/studies/small/links", json={"count": 2}, headers=bearer("x")).status_code
    assert links == 401
    from tests.server.conftest import admin_headers

    created = client.post(
        "/api/v1/admin/studies/small/links", json={"count": 2, "note": "lab"}, headers=admin_headers()
    )
    assert created.status_code == 201
    codes = [link["code"] for link in created.json()["links"]]
    assert all(link["url"].endswith(f"/s/small#code={link['code']}") for link in created.json()["links"])
    first = enter(client, link_code=codes[0])
    again = enter(client, link_code=codes[0], resume_token=first["token"])
    other = enter(client, link_code=codes[1])
    assert again["resumed"] and again["state"]["participant_id"] == first["state"]["participant_id"]
    assert other["state"]["participant_id"] != first["state"]["participant_id"]
    unknown = client.post(ENTER, json={"link_code": "not-a-real-code-123"})
    assert unknown.status_code == 404
    assert unknown.json()["error"] == "unknown_link"


@pytest.mark.parametrize(
    ("body", "error"),
    [
        ({}, "entry_id_required"),
        ({"prolific_pid": "p6", "study_id": "OTHER"}, "wrong_prolific_study"),
        ({"study_id": "STUDY1"}, "missing_prolific_pid"),
        ({"prolific_pid": "p6", "link_code": "abcdefghijkl"}, "ambiguous_entry"),
        ({"prolific_pid": "../../etc/passwd"}, "invalid_input"),
        ({"prolific_pid": "p6", "extra": 1}, "invalid_input"),
    ],
)
def test_bad_entries_are_refused_with_a_reason(client: TestClient, small_app: FastAPI, body: dict, error: str):
    response = client.post(ENTER, json=body)
    assert response.status_code == 422
    assert response.json()["error"] == error
    assert response.json()["detail"]
    assert count(small_app, Participant) == 0


def test_unknown_study_is_not_found(client: TestClient):
    response = client.post("/api/v1/studies/nope/entries", json={})
    assert response.status_code == 404
    assert response.json()["error"] == "study_not_found"


def _at_pre_survey(client: TestClient) -> dict[str, str]:
    headers = bearer(enter(client, prolific_pid="p7", study_id="STUDY1")["token"])
    client.post("/api/v1/participant/consent", json={"agree": True}, headers=headers).raise_for_status()
    client.post("/api/v1/participant/pages/instructions-1/ack", json={}, headers=headers).raise_for_status()
    return headers


@pytest.mark.parametrize(
    ("answers", "location", "fragment"),
    [
        ({"preferred_speed_m_s": 31, "priority": "lane"}, "answers.preferred_speed_m_s", "outside 20..30"),
        ({"preferred_speed_m_s": 25, "priority": "fast"}, "answers.priority", "one of lane, speed"),
        ({"priority": "lane"}, "answers.preferred_speed_m_s", "required"),
        ({"preferred_speed_m_s": "25", "priority": "lane"}, "answers.preferred_speed_m_s", "number is expected"),
        ({"preferred_speed_m_s": 25, "priority": "lane", "age": 3}, "answers.age", "not an item"),
    ],
)
def test_invalid_survey_answers_are_refused_and_nothing_is_stored(client, small_app, answers, location, fragment):
    headers = _at_pre_survey(client)
    response = client.post("/api/v1/participant/surveys/pre-survey", json={"answers": answers}, headers=headers)
    assert response.status_code == 422
    body = response.json()
    assert body["error"] == "invalid_answers"
    assert any(p["location"] == location and fragment in p["message"] for p in body["problems"]), body
    assert count(small_app, SurveyAnswer) == 0
    state = client.get("/api/v1/participant/state", headers=headers).json()
    assert state["current_page_id"] == "pre-survey"


def test_likert_values_must_be_whole_points_in_range(client, small_app, small_protocol):
    headers = _at_pre_survey(client)
    client.post(
        "/api/v1/participant/surveys/pre-survey",
        json={"answers": {"preferred_speed_m_s": 22.5, "priority": "speed"}},
        headers=headers,
    ).raise_for_status()
    finish = episode_finisher(small_app.state.interject.db)
    state = client.get("/api/v1/participant/state", headers=headers).json()
    while state["current_page_id"] != "block-1-survey":
        page = next(p for p in state["pages"] if p["id"] == state["current_page_id"])
        finish(page["episode_id"])
        state = client.get("/api/v1/participant/state", headers=headers).json()
    for bad in (0, 8, 4.5, True, "4"):
        response = client.post(
            "/api/v1/participant/surveys/block-1-survey",
            json={"answers": {"drove_well": bad, "adapted_well": 4}},
            headers=headers,
        )
        assert response.status_code == 422, bad
    assert count(small_app, SurveyAnswer) == 2  # only the pre-survey


def test_resent_submission_is_stored_once_and_a_changed_one_refused(client: TestClient, small_app: FastAPI):
    headers = _at_pre_survey(client)
    body = {"answers": {"preferred_speed_m_s": 24, "priority": "lane"}}
    first = client.post("/api/v1/participant/surveys/pre-survey", json=body, headers=headers)
    resent = client.post("/api/v1/participant/surveys/pre-survey", json=body, headers=headers)
    assert first.status_code == resent.status_code == 200
    assert first.json()["current_page_id"] == resent.json()["current_page_id"] == "practice"
    changed = client.post(
        "/api/v1/participant/surveys/pre-survey",
        json={"answers": {"preferred_speed_m_s": 29, "priority": "lane"}},
        headers=headers,
    )
    assert changed.status_code == 409
    assert changed.json()["error"] == "already_answered"
    assert count(small_app, SurveyAnswer) == 2


def test_pages_cannot_be_skipped(client: TestClient, small_app: FastAPI):
    headers = bearer(enter(client, prolific_pid="p8", study_id="STUDY1")["token"])
    response = client.post(
        "/api/v1/participant/surveys/block-1-survey", json={"answers": {"drove_well": 3}}, headers=headers
    )
    assert response.status_code == 409
    assert response.json()["error"] == "page_not_current"
    missing = client.post("/api/v1/participant/surveys/block-9-survey", json={"answers": {}}, headers=headers)
    assert missing.status_code == 404
    assert count(small_app, SurveyAnswer) == 0


def test_tokens_are_scoped_to_their_participant(client: TestClient, small_app: FastAPI):
    alice = enter(client, prolific_pid="alice", study_id="STUDY1")
    bob = enter(client, prolific_pid="bob", study_id="STUDY1")
    bob_episode = next(p["episode_id"] for p in bob["state"]["pages"] if p["kind"] == "episode")
    seen = client.get(f"/api/v1/participant/episodes/{bob_episode}", headers=bearer(alice["token"]))
    assert seen.status_code == 404
    own = client.get(f"/api/v1/participant/episodes/{bob_episode}", headers=bearer(bob["token"]))
    assert own.status_code == 200
    event = {"events": [{"event_id": "e1", "kind": "blur", "episode_id": bob_episode}]}
    assert client.post("/api/v1/participant/events", json=event, headers=bearer(alice["token"])).status_code == 404
    with small_app.state.interject.db.session() as session:
        hashes = set(session.scalars(select(Participant.token_sha256)))
    assert alice["token"] not in hashes and bob["token"] not in hashes  # only hashes are stored
    for headers in ({}, bearer("not-a-token"), bearer("x" * 500), {"Authorization": "Basic abc"}):
        response = client.get("/api/v1/participant/state", headers=headers)
        assert response.status_code == 401
        assert response.json()["error"] in {"missing_token", "unknown_token"}
    assert count(small_app, ClientEvent) == 0


def test_client_events_are_stored_once(client: TestClient, small_app: FastAPI):
    entry = enter(client, prolific_pid="p9", study_id="STUDY1")
    episode_id = next(p["episode_id"] for p in entry["state"]["pages"] if p["kind"] == "episode")
    batch = {
        "events": [
            {"event_id": "a1", "kind": "hidden", "page_id": "consent", "client_time_ms": 1.7e12},
            {"event_id": "a2", "kind": "reconnect", "episode_id": episode_id, "detail": {"attempt": 2}},
        ]
    }
    headers = bearer(entry["token"])
    assert client.post("/api/v1/participant/events", json=batch, headers=headers).json() == {
        "stored": 2,
        "duplicates": 0,
    }
    assert client.post("/api/v1/participant/events", json=batch, headers=headers).json() == {
        "stored": 0,
        "duplicates": 2,
    }
    assert count(small_app, ClientEvent) == 2


def test_episodes_are_planned_at_entry_with_conditions_and_seeds(client, small_app, small_protocol):
    entry = enter(client, prolific_pid="p10", study_id="STUDY1")
    with small_app.state.interject.db.session() as session:
        participant = session.scalars(select(Participant)).one()
        episodes = session.scalars(select(Episode).order_by(Episode.id)).all()
        assert participant.status == ParticipantStatus.ACTIVE
    assert episodes[0].is_practice and episodes[0].seed == 99 and episodes[0].method == "random"
    blocks = [(e.block_index, e.episode_index, e.seed) for e in episodes[1:]]
    assert blocks == [(b, i, seed) for b in range(3) for i, seed in enumerate([7, 8])]
    order = [e.condition_id for e in episodes[1::2]]
    assert sorted(order) == ["ours", "random", "uncertainty"]
    pages = [p["id"] for p in entry["state"]["pages"]]
    assert pages[:4] == ["consent", "instructions-1", "pre-survey", "practice"]
    assert pages[-2:] == ["final-survey", "complete"]
