"""The researcher API: admin token on every route, progress and balance, links, summary, exports."""

from __future__ import annotations

import io
import json
import random
import statistics
import zipfile
from pathlib import Path

import pyarrow.csv as pa_csv
import pyarrow.parquet as pq
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import select

from backend.envs.scenarios import scenario_order
from backend.server.app import create_app
from backend.server.db.models import Episode, StepFeatures
from backend.server.export import EXPORT_TABLES
from backend.server.protocol import LoadedProtocol, parse_protocol
from backend.server.services.studies import StudyChangedError
from tests.server.conftest import SMALL_STUDY, admin_headers, bearer, make_settings
from tests.server.walk import Walk, episode_finisher, walk_participant

ADMIN = "/api/v1/admin"


def _walk(client: TestClient, app: FastAPI, protocol: LoadedProtocol, pid: str, seed: int) -> Walk:
    finish = episode_finisher(app.state.interject.db)
    entry = {"prolific_pid": pid, "study_id": "STUDY1"}
    return walk_participant(client, "small", entry, finish, protocol.protocol, random.Random(seed))


@pytest.fixture
def walked(client: TestClient, small_app: FastAPI, small_protocol: LoadedProtocol) -> list[Walk]:
    walks = [_walk(client, small_app, small_protocol, f"w{i}", i) for i in range(3)]
    client.post("/api/v1/studies/small/entries", json={"prolific_pid": "halfway", "study_id": "STUDY1"})
    return walks


def test_every_admin_route_needs_the_admin_token(client: TestClient, small_app: FastAPI):
    participant = client.post("/api/v1/studies/small/entries", json={"prolific_pid": "p", "study_id": "STUDY1"})
    admin_routes = [
        (method, path.replace("{slug}", "small").replace("{table}", "participants").replace("{episode_id}", "0" * 24))
        for path, operations in small_app.openapi()["paths"].items()
        if path.startswith(ADMIN)
        for method in operations
    ]
    assert len(admin_routes) == 12
    for headers in ({}, bearer("wrong-" + "x" * 40), bearer(participant.json()["token"])):
        for method, path in admin_routes:
            response = client.request(method, path, headers=headers, json={"count": 1, "is_open": False})
            assert response.status_code == 401, (method, path)
            assert response.json()["error"] in {"missing_token", "unknown_token"}
    assert client.get(f"{ADMIN}/studies/small", headers=admin_headers()).json()["is_open"] is True


def test_progress_balance_and_participants(client: TestClient, walked: list[Walk]):
    detail = client.get(f"{ADMIN}/studies/small", headers=admin_headers()).json()
    assert detail["participants"] == {"active": 1, "completed": 3, "declined": 0, "dropped": 0, "screened_out": 0}
    assert [(o["completed"], o["active"]) for o in detail["orders"]] == [(1, 0), (1, 0), (1, 0), (0, 1), (0, 0), (0, 0)]
    assert {c["condition_id"]: c["blocks_rated"] for c in detail["condition_progress"]} == {
        "ours": 3,
        "uncertainty": 3,
        "random": 3,
    }
    assert all(c["episodes"]["completed"] == 6 and c["episodes"]["pending"] <= 2 for c in detail["condition_progress"])
    assert [c["method"] for c in detail["conditions"]] == ["evoi", "uncertainty", "random"]
    assert detail["live_participants"] == 1  # the completed ones are no longer live
    participants = client.get(f"{ADMIN}/studies/small/participants", headers=admin_headers()).json()
    assert [p["status"] for p in participants] == ["completed"] * 3 + ["active"]
    assert participants[-1]["current_page_id"] == "consent"
    assert all(p["pages_total"] == 15 for p in participants)  # 4 + 3 x (2 + 1) + 2
    assert participants[0]["condition_order"] == ["ours", "uncertainty", "random"]
    assert [p["participant_id"] for p in participants[:3]] == [w.participant_id for w in walked]


def test_summary_matches_the_answers_sent(client: TestClient, walked: list[Walk]):
    summary = client.get(f"{ADMIN}/studies/small/summary", headers=admin_headers()).json()
    assert summary["participants"]["completed"] == 3
    assert summary["completion_rate"] == 1.0
    assert summary["attention_check"] == {"passed": 3, "failed": 0}
    assert summary["episodes"]["completed"] == 18
    participants = client.get(f"{ADMIN}/studies/small/participants", headers=admin_headers()).json()
    sent: dict[tuple[str, str], list[int]] = {}
    for walk, participant in zip(walked, participants, strict=False):
        for block, condition in enumerate(participant["condition_order"]):
            for item, value in walk.answers[f"block-{block + 1}-survey"].items():
                if item != "attention_check":
                    sent.setdefault((condition, item), []).append(value)
    for row in summary["likert"]:
        values = sent[(row["condition_id"], row["item_id"])]
        assert row["n"] == len(values) == 3
        assert row["mean"] == pytest.approx(statistics.fmean(values))
        assert row["se"] == pytest.approx(statistics.stdev(values) / 3**0.5)
    assert len(summary["likert"]) == 6


def test_exports_are_stamped_documented_and_free_of_secrets(client: TestClient, walked: list[Walk]):
    sha = client.get(f"{ADMIN}/studies/small", headers=admin_headers()).json()["protocol_sha256"]
    dictionary = {
        t["name"]: t for t in client.get(f"{ADMIN}/data-dictionary", headers=admin_headers()).json()["tables"]
    }
    assert set(dictionary) == set(EXPORT_TABLES)
    for name in EXPORT_TABLES:
        documented = [c["name"] for c in dictionary[name]["columns"]]
        assert all(c["description"] for c in dictionary[name]["columns"]), name
        csv = client.get(f"{ADMIN}/studies/small/export/{name}", headers=admin_headers())
        parquet = client.get(f"{ADMIN}/studies/small/export/{name}?format=parquet", headers=admin_headers())
        assert csv.status_code == parquet.status_code == 200
        assert csv.headers["content-type"].startswith("text/csv")
        from_csv = pa_csv.read_csv(io.BytesIO(csv.content))
        from_parquet = pq.read_table(io.BytesIO(parquet.content))
        assert from_csv.column_names == from_parquet.column_names == documented
        assert not {"token_sha256", "code_sha256"} & set(documented)
        assert from_csv.num_rows == from_parquet.num_rows
        assert set(from_parquet.column("protocol_sha256").to_pylist()) <= {sha}
        assert set(from_parquet.column("study_slug").to_pylist()) <= {"small"}
    answers = pq.read_table(
        io.BytesIO(
            client.get(f"{ADMIN}/studies/small/export/survey_answers?format=parquet", headers=admin_headers()).content
        )
    )
    assert answers.num_rows == sum(len(a) for w in walked for a in w.answers.values())
    field = answers.schema.field("page_time_ms")
    assert b"[ms]" in field.metadata[b"description"]


def test_step_features_are_exported_with_an_empty_gap_for_no_car_ahead(
    client: TestClient, small_app: FastAPI, walked: list[Walk]
):
    with small_app.state.interject.db.session(write=True) as session:
        episode_id = session.scalars(select(Episode.id).order_by(Episode.id)).first()
        session.add_all(
            StepFeatures(
                episode_id=episode_id,
                step_index=step,
                collision=0.0,
                lane=2,
                forward_speed_m_s=24.5,
                gap_m=gap,
                lane_change=float(step),
                acceleration_change=0.0,
                on_road=1.0,
            )
            for step, gap in enumerate([None, 31.25])
        )
        session.commit()
    dictionary = {
        t["name"]: t for t in client.get(f"{ADMIN}/data-dictionary", headers=admin_headers()).json()["tables"]
    }
    columns = {c["name"]: c for c in dictionary["step_features"]["columns"]}
    assert (columns["gap_m"]["type"], columns["lane"]["type"]) == ("float", "integer")
    assert "[m]" in columns["gap_m"]["description"] and "no car ahead" in columns["gap_m"]["description"]
    parquet = client.get(f"{ADMIN}/studies/small/export/step_features?format=parquet", headers=admin_headers())
    table = pq.read_table(io.BytesIO(parquet.content))
    assert table.column("gap_m").to_pylist() == [None, 31.25]
    assert table.column("step_index").to_pylist() == [0, 1]
    csv = client.get(f"{ADMIN}/studies/small/export/step_features", headers=admin_headers())
    assert pa_csv.read_csv(io.BytesIO(csv.content)).column("gap_m").to_pylist() == [None, 31.25]


def test_exports_carry_each_drives_position_and_scenario_and_each_participants_key(tmp_path: Path):
    text = SMALL_STUDY.replace("countdown_s: 1}", "countdown_s: 1, order: latin_square}")
    loaded = parse_protocol(text)
    app = create_app(make_settings(tmp_path), loaded)
    try:
        client = TestClient(app)
        for i in range(4):
            entry = {"prolific_pid": f"x{i}", "study_id": "STUDY1"}
            assert client.post("/api/v1/studies/small/entries", json=entry).status_code == 200
        dictionary = {
            t["name"]: t for t in client.get(f"{ADMIN}/data-dictionary", headers=admin_headers()).json()["tables"]
        }
        episode_columns = {c["name"]: c for c in dictionary["episodes"]["columns"]}
        participant_columns = {c["name"]: c for c in dictionary["participants"]["columns"]}
        assert episode_columns["scenario_index"]["type"] == "integer"
        assert "seed list" in episode_columns["scenario_index"]["description"]
        assert "Position within the block" in episode_columns["episode_index"]["description"]
        assert "latin_square" in participant_columns["scenario_order_index"]["description"]

        def exported(name: str) -> list[dict]:
            response = client.get(f"{ADMIN}/studies/small/export/{name}?format=parquet", headers=admin_headers())
            return pq.read_table(io.BytesIO(response.content)).to_pylist()

        keys = {row["id"]: row["scenario_order_index"] for row in exported("participants")}
        assert sorted(keys.values()) == [0, 0, 1, 1]  # the two rows of a Latin square over two seeds, balanced
        conditions = [condition.id for condition in loaded.protocol.conditions]
        episodes = [row for row in exported("episodes") if not row["is_practice"]]
        assert len(episodes) == 4 * 3 * 2
        for row in episodes:
            key, condition = keys[row["participant_id"]], conditions.index(row["condition_id"])
            order = scenario_order(2, "latin_square", key, condition)
            assert row["scenario_index"] == order[row["episode_index"]]
            assert row["seed"] == [7, 8][row["scenario_index"]]
        assert any(row["scenario_index"] != row["episode_index"] for row in episodes)
        csv = client.get(f"{ADMIN}/studies/small/export/episodes", headers=admin_headers())
        from_csv = pa_csv.read_csv(io.BytesIO(csv.content)).to_pylist()
        assert [(r["scenario_index"], r["seed"]) for r in from_csv] == [
            (r["scenario_index"], r["seed"]) for r in exported("episodes")
        ]
    finally:
        app.state.interject.db.dispose()


def test_export_bundle_holds_everything(client: TestClient, walked: list[Walk]):
    response = client.get(f"{ADMIN}/studies/small/export.zip", headers=admin_headers())
    assert response.status_code == 200
    archive = zipfile.ZipFile(io.BytesIO(response.content))
    names = set(archive.namelist())
    for table in EXPORT_TABLES:
        assert {f"csv/{table}.csv", f"parquet/{table}.parquet"} <= names
    assert archive.read("protocol.yaml").decode() == SMALL_STUDY
    assert json.loads(archive.read("manifest.json"))["study"] == "small"


def test_unknown_table_or_format_is_a_clear_422(client: TestClient):
    for path in (f"{ADMIN}/studies/small/export/secrets", f"{ADMIN}/studies/small/export/queries?format=xlsx"):
        response = client.get(path, headers=admin_headers())
        assert response.status_code == 422
        assert response.json()["error"] == "invalid_input"
    assert client.get(f"{ADMIN}/studies/none/summary", headers=admin_headers()).status_code == 404


def test_closing_a_study_stops_new_entries_but_not_those_inside(client: TestClient):
    inside = client.post("/api/v1/studies/small/entries", json={"prolific_pid": "in", "study_id": "STUDY1"}).json()
    closed = client.patch(f"{ADMIN}/studies/small", json={"is_open": False}, headers=admin_headers())
    assert closed.status_code == 200 and closed.json()["is_open"] is False
    refused = client.post("/api/v1/studies/small/entries", json={"prolific_pid": "new", "study_id": "STUDY1"})
    assert refused.status_code == 409 and refused.json()["error"] == "study_closed"
    entry = {"prolific_pid": "in", "study_id": "STUDY1", "resume_token": inside["token"]}
    back = client.post("/api/v1/studies/small/entries", json=entry)
    assert back.status_code == 200 and back.json()["state"]["participant_id"] == inside["state"]["participant_id"]


def test_a_protocol_cannot_change_under_its_participants(tmp_path: Path, small_protocol: LoadedProtocol):
    first = create_app(make_settings(tmp_path), small_protocol)
    TestClient(first).post("/api/v1/studies/small/entries", json={"prolific_pid": "a", "study_id": "STUDY1"})
    first.state.interject.db.dispose()
    changed = parse_protocol(SMALL_STUDY.replace("c: 0.05", "c: 0.5"))
    with pytest.raises(StudyChangedError, match="new slug"):
        create_app(make_settings(tmp_path), changed)
    same = create_app(make_settings(tmp_path), small_protocol)  # a restart with the same text is fine
    same.state.interject.db.dispose()


def test_only_synthetic_links_mark_participants_synthetic_and_the_mark_is_exported(tmp_path: Path):
    protocol = parse_protocol(SMALL_STUDY.replace("links: true", "links: false"), source="small.yaml")
    app = create_app(make_settings(tmp_path), protocol)
    client = TestClient(app)
    entries = f"{ADMIN}/studies/small/links"
    person = client.post(entries, json={"count": 1}, headers=admin_headers()).json()["links"][0]["code"]
    bot = client.post(entries, json={"count": 1, "synthetic": True}, headers=admin_headers()).json()["links"][0]
    refused = client.post("/api/v1/studies/small/entries", json={"link_code": person})
    assert refused.status_code == 422 and refused.json()["error"] == "entry_not_allowed"  # links are off here
    first = client.post("/api/v1/studies/small/entries", json={"link_code": bot["code"]})
    assert first.status_code == 200 and first.json()["resumed"] is False
    resume = {"link_code": bot["code"], "resume_token": first.json()["token"]}
    again = client.post("/api/v1/studies/small/entries", json=resume).json()
    assert again["resumed"] is True and again["state"]["participant_id"] == first.json()["state"]["participant_id"]
    client.post("/api/v1/studies/small/entries", json={"prolific_pid": "human", "study_id": "STUDY1"})
    rows = client.get(f"{ADMIN}/studies/small/participants", headers=admin_headers()).json()
    assert sorted((row["external_id"].startswith("link-"), row["is_synthetic"]) for row in rows) == [
        (False, False),
        (True, True),
    ]
    exported = client.get(f"{ADMIN}/studies/small/export/participants?format=csv", headers=admin_headers()).text
    table = pa_csv.read_csv(io.BytesIO(exported.encode()))
    assert sorted(table.column("is_synthetic").to_pylist()) == [False, True]
    app.state.interject.db.dispose()
