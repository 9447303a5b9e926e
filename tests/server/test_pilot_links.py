"""Pilot links: only the admin token makes them; their participants are marked pilot, shown apart and never
counted in counterbalancing."""

from __future__ import annotations

import io
import random
from pathlib import Path

import pyarrow.csv as pa_csv
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import select

from backend.server.app import create_app
from backend.server.assignment import order_loads
from backend.server.db.models import Participant, Study
from backend.server.protocol import LoadedProtocol, parse_protocol
from tests.server.conftest import SMALL_STUDY, admin_headers, bearer, make_settings
from tests.server.walk import Walk, episode_finisher, walk_participant

ADMIN = "/api/v1/admin"
LINKS = f"{ADMIN}/studies/small/links"


def _pilot_link(client: TestClient) -> str:
    response = client.post(LINKS, json={"count": 1, "pilot": True, "note": "pilot"}, headers=admin_headers())
    assert response.status_code == 201
    return response.json()["links"][0]["code"]


def _walk(client: TestClient, app: FastAPI, protocol: LoadedProtocol, entry: dict, seed: int) -> Walk:
    finish = episode_finisher(app.state.interject.db)
    walk = walk_participant(client, "small", entry, finish, protocol.protocol, random.Random(seed))
    assert walk.final_state["status"] == "completed"
    return walk


def _order_of(app: FastAPI, public_id: str) -> int:
    with app.state.interject.db.session() as session:
        return session.scalars(select(Participant.order_index).where(Participant.public_id == public_id)).one()


def test_the_pilot_link_endpoint_refuses_without_the_admin_token(client: TestClient):
    participant = client.post("/api/v1/studies/small/entries", json={"prolific_pid": "p", "study_id": "STUDY1"})
    for headers in ({}, bearer("wrong-" + "x" * 40), bearer(participant.json()["token"])):
        refused = client.post(LINKS, json={"count": 1, "pilot": True}, headers=headers)
        assert refused.status_code == 401 and refused.json()["error"] in {"missing_token", "unknown_token"}
    both = client.post(LINKS, json={"count": 1, "pilot": True, "synthetic": True}, headers=admin_headers())
    assert both.status_code == 422 and "not both" in both.text


def test_a_completed_pilot_leaves_counterbalancing_and_the_dashboard_counts_as_they_were(
    client: TestClient, small_app: FastAPI, small_protocol: LoadedProtocol
):
    first = _walk(client, small_app, small_protocol, {"prolific_pid": "real1", "study_id": "STUDY1"}, 0)
    with small_app.state.interject.db.session() as session:
        study_id = session.scalars(select(Study.id)).one()
        before = order_loads(session, study_id, 6)
    pilot = _walk(client, small_app, small_protocol, {"link_code": _pilot_link(client)}, 1)
    with small_app.state.interject.db.session() as session:
        assert order_loads(session, study_id, 6) == before
    assert (_order_of(small_app, first.participant_id), _order_of(small_app, pilot.participant_id)) == (0, 1)
    second = client.post("/api/v1/studies/small/entries", json={"prolific_pid": "real2", "study_id": "STUDY1"})
    assert second.json()["state"]["participant_id"] != pilot.participant_id
    assert _order_of(small_app, second.json()["state"]["participant_id"]) == 1  # the pilot's order is still free

    detail = client.get(f"{ADMIN}/studies/small", headers=admin_headers()).json()
    assert detail["participants"] == {"active": 1, "completed": 1, "declined": 0, "dropped": 0, "screened_out": 0}
    assert detail["pilots"] == {"active": 0, "completed": 1, "declined": 0, "dropped": 0, "screened_out": 0}
    assert [(o["completed"], o["active"]) for o in detail["orders"]][:3] == [(1, 0), (0, 1), (0, 0)]
    assert {c["condition_id"]: c["blocks_rated"] for c in detail["condition_progress"]} == dict.fromkeys(
        ("ours", "uncertainty", "random"), 1
    )
    rows = client.get(f"{ADMIN}/studies/small/participants", headers=admin_headers()).json()
    assert [(row["participant_id"], row["is_pilot"]) for row in rows] == [
        (first.participant_id, False),
        (pilot.participant_id, True),
        (second.json()["state"]["participant_id"], False),
    ]
    exported = client.get(f"{ADMIN}/studies/small/export/participants?format=csv", headers=admin_headers()).text
    assert pa_csv.read_csv(io.BytesIO(exported.encode())).column("is_pilot").to_pylist() == [False, True, False]


def test_pilot_links_enter_a_closed_study_that_allows_no_links(tmp_path: Path):
    protocol = parse_protocol(SMALL_STUDY.replace("links: true", "links: false"), source="small.yaml")
    app = create_app(make_settings(tmp_path), protocol)
    client = TestClient(app)
    person = client.post(LINKS, json={"count": 1}, headers=admin_headers()).json()["links"][0]["code"]
    pilot = _pilot_link(client)
    client.patch(f"{ADMIN}/studies/small", json={"is_open": False}, headers=admin_headers()).raise_for_status()
    refused = client.post("/api/v1/studies/small/entries", json={"link_code": person})
    assert refused.status_code == 422 and refused.json()["error"] == "entry_not_allowed"
    closed = client.post("/api/v1/studies/small/entries", json={"prolific_pid": "late", "study_id": "STUDY1"})
    assert closed.status_code == 409 and closed.json()["error"] == "study_closed"
    entered = client.post("/api/v1/studies/small/entries", json={"link_code": pilot})
    assert entered.status_code == 200
    rows = client.get(f"{ADMIN}/studies/small/participants", headers=admin_headers()).json()
    assert [(row["is_pilot"], row["is_synthetic"]) for row in rows] == [(True, False)]
    app.state.interject.db.dispose()
