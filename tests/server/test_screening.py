"""The connection and device check: the ping and download it measures against, the report the server
compares with the protocol's thresholds, and a screened-out participant stored with their figures, stopped,
and no longer holding their counterbalancing slot."""

from __future__ import annotations

import io
import random
import time
from collections.abc import Iterator
from pathlib import Path

import pyarrow.csv as pa_csv
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import select

from analysis.data import load_study
from analysis.metrics import participant_metrics, study_episodes
from backend.server.app import create_app
from backend.server.assignment import order_loads
from backend.server.db.models import Participant, ParticipantStatus, Study
from backend.server.protocol import ProtocolError, parse_protocol
from backend.server.services.screening import DOWNLOAD_BYTES
from tests.server.conftest import SMALL_STUDY, admin_headers, bearer, make_settings
from tests.server.walk import episode_finisher, walk_participant

SCREENING = """\
screening:
  max_round_trip_ms: 200
  min_throughput_mbit_s: 1
  min_viewport_width_px: 800
  min_viewport_height_px: 600
  screened_out: {prolific_redirect_url: "https://app.prolific.com/submissions/complete?cc=SCREENED"}
"""
STUDY = SMALL_STUDY + SCREENING
GOOD = {
    "round_trip_ms": 35.5,
    "throughput_mbit_s": 48.0,
    "viewport_width_px": 1280,
    "viewport_height_px": 720,
    "touch_only": False,
}
BAD_NETWORK = {**GOOD, "round_trip_ms": 450.0, "throughput_mbit_s": 0.4}
REPORT = "/api/v1/participant/screening"
PING = "/api/v1/participant/screening/ping"
DOWNLOAD = "/api/v1/participant/screening/download"


def _app(tmp_path: Path, database_url: str | None = None, text: str = STUDY, **settings: object) -> FastAPI:
    return create_app(make_settings(tmp_path, database_url, **settings), parse_protocol(text, source="small.yaml"))


@pytest.fixture
def app(tmp_path: Path) -> Iterator[FastAPI]:
    app = _app(tmp_path)
    yield app
    app.state.interject.db.dispose()


@pytest.fixture
def client(app: FastAPI) -> TestClient:
    return TestClient(app)


def _consented(client: TestClient, pid: str) -> dict[str, str]:
    """A Prolific participant who has just agreed: their headers (the screening page is current)."""
    entered = client.post("/api/v1/studies/small/entries", json={"prolific_pid": pid, "study_id": "STUDY1"})
    entered.raise_for_status()
    headers = bearer(entered.json()["token"])
    state = client.post("/api/v1/participant/consent", json={"agree": True}, headers=headers).json()
    assert state["current_page_id"] == "screening"
    return headers


def _participant(app: FastAPI, pid: str) -> Participant:
    with app.state.interject.db.session() as session:
        participant = session.scalars(select(Participant).where(Participant.external_id == pid)).one()
        session.expunge(participant)
        return participant


def test_the_check_page_follows_consent_with_the_protocols_thresholds(client: TestClient):
    entered = client.post("/api/v1/studies/small/entries", json={"prolific_pid": "p1", "study_id": "STUDY1"}).json()
    pages = entered["state"]["pages"]
    assert [page["id"] for page in pages[:3]] == ["consent", "screening", "instructions-1"]
    assert pages[1] == {
        "kind": "screening",
        "id": "screening",
        "title": "Checking your connection",
        "text": pages[1]["text"],
        "min_throughput_mbit_s": 1.0,
        "max_round_trip_ms": 200.0,
        "min_viewport_width_px": 800,
        "min_viewport_height_px": 600,
        "allow_touch_only": False,
        "download_bytes": DOWNLOAD_BYTES,
    }


def test_the_defaults_are_sharpies_and_bad_thresholds_are_located_in_the_file():
    screening = parse_protocol(SMALL_STUDY + "screening: {}\n", source="small.yaml").protocol.screening
    assert screening is not None
    assert (screening.min_throughput_mbit_s, screening.max_round_trip_ms) == (1.0, 200.0)
    assert (screening.min_viewport_width_px, screening.min_viewport_height_px, screening.allow_touch_only) == (
        360,
        480,
        False,
    )
    assert parse_protocol(SMALL_STUDY, source="small.yaml").protocol.screening is None
    bad = "screening:\n  max_round_trip_ms: 0\n  min_viewport_width_px: 2.5\n  speed: fast\n"
    with pytest.raises(ProtocolError) as refused:
        parse_protocol(SMALL_STUDY + bad, source="small.yaml")
    found = {(problem.location, problem.line) for problem in refused.value.problems}
    line = SMALL_STUDY.count("\n") + 2
    assert found == {
        ("screening.max_round_trip_ms", line),
        ("screening.min_viewport_width_px", line + 1),
        ("screening.speed", line + 2),
    }


def test_a_passing_participant_walks_the_whole_plan(client: TestClient, app: FastAPI):
    protocol = parse_protocol(STUDY, source="small.yaml").protocol
    entry = {"prolific_pid": "walker", "study_id": "STUDY1"}
    walk = walk_participant(
        client, "small", entry, episode_finisher(app.state.interject.db), protocol, random.Random(0)
    )
    assert walk.final_state["status"] == "completed"
    assert _participant(app, "walker").screening_round_trip_ms == 20.0


def test_ping_and_download_measure_a_passing_participant_who_moves_on(client: TestClient, app: FastAPI):
    headers = _consented(client, "fast")
    trips = []
    for _ in range(5):
        sent = time.perf_counter()
        pong = client.get(PING, headers=headers)
        trips.append((time.perf_counter() - sent) * 1000)
        assert pong.status_code == 200 and pong.json() == {"pong": True}
    download = client.get(DOWNLOAD, headers=headers)
    assert download.status_code == 200
    assert download.headers["content-type"] == "application/octet-stream"
    assert len(download.content) == DOWNLOAD_BYTES == 262_144
    assert len(set(download.content[:4096])) > 200  # incompressible bytes, not a run of zeros
    assert client.get(DOWNLOAD, headers=headers).content == download.content  # fixed: the same every time

    report = {**GOOD, "round_trip_ms": round(sorted(trips)[2], 3), "page_time_ms": 2500.0}
    state = client.post(REPORT, json=report, headers=headers).json()
    assert (state["status"], state["current_page_id"], state["screened_out"]) == ("active", "instructions-1", None)
    stored = _participant(app, "fast")
    assert stored.status == ParticipantStatus.ACTIVE
    assert (stored.screening_round_trip_ms, stored.screening_throughput_mbit_s) == (report["round_trip_ms"], 48.0)
    assert (stored.screening_viewport_width_px, stored.screening_viewport_height_px) == (1280, 720)
    assert stored.screening_touch_only is False and stored.screening_failed is None
    assert stored.screened_at is not None
    again = client.post(REPORT, json=report, headers=headers)  # a resent report after a lost answer
    assert again.status_code == 200 and again.json()["current_page_id"] == "instructions-1"
    other = client.post(REPORT, json=BAD_NETWORK, headers=headers)
    assert other.status_code == 409 and other.json()["error"] == "already_answered"
    assert _participant(app, "fast").screening_round_trip_ms == report["round_trip_ms"]


def test_a_screened_out_participant_is_stored_with_their_figures_and_frees_their_slot(
    tmp_path: Path, database_url: str
):
    app = _app(tmp_path, database_url)
    client = TestClient(app)
    try:
        first = _consented(client, "slow")
        with app.state.interject.db.session() as session:
            study_id = session.scalars(select(Study.id)).one()
            assert [load.active for load in order_loads(session, study_id, 6)] == [1, 0, 0, 0, 0, 0]
        state = client.post(REPORT, json=BAD_NETWORK, headers=first).json()
        assert state["status"] == "screened_out" and state["current_page_id"] == "screening"
        assert state["screened_out"] == {
            "title": "Sorry, this study cannot run here",
            "message": state["screened_out"]["message"],
            "failed": ["round_trip", "throughput"],
            "prolific": True,
            "return_url": "https://app.prolific.com/submissions/complete?cc=SCREENED",
        }
        stored = _participant(app, "slow")
        assert stored.status == ParticipantStatus.SCREENED_OUT
        assert (stored.screening_round_trip_ms, stored.screening_throughput_mbit_s) == (450.0, 0.4)
        assert (stored.screening_viewport_width_px, stored.screening_viewport_height_px) == (1280, 720)
        assert stored.screening_failed == "round_trip,throughput" and stored.order_index == 0
        with app.state.interject.db.session() as session:
            assert [load.taken for load in order_loads(session, study_id, 6)] == [0] * 6
        _consented(client, "next")  # the slot the screened-out participant held goes to the next person
        assert _participant(app, "next").order_index == 0

        # Stopped: nothing further is accepted, and their figures stand.
        ack = client.post("/api/v1/participant/pages/instructions-1/ack", json={}, headers=first)
        assert ack.status_code == 409 and ack.json()["error"] in {"screened_out", "page_not_current"}
        passing = client.post(REPORT, json=GOOD, headers=first)
        assert passing.status_code == 409 and passing.json()["error"] == "already_answered"
        assert client.post(REPORT, json=BAD_NETWORK, headers=first).json()["status"] == "screened_out"
        assert client.get("/api/v1/participant/state", headers=first).json()["status"] == "screened_out"
        assert _participant(app, "slow").screening_failed == "round_trip,throughput"
        # Coming back with the link (e.g. a reload that lost the tab's state): the screened-out page again, and
        # no slot taken.
        token = first["Authorization"].removeprefix("Bearer ")
        entry = {"prolific_pid": "slow", "study_id": "STUDY1", "resume_token": token}
        back = client.post("/api/v1/studies/small/entries", json=entry)
        assert back.status_code == 200 and back.json()["resumed"] is True
        assert back.json()["state"]["status"] == "screened_out"
        assert back.json()["state"]["screened_out"]["return_url"] == (
            "https://app.prolific.com/submissions/complete?cc=SCREENED"
        )
        assert _participant(app, "slow").status == ParticipantStatus.SCREENED_OUT
        with app.state.interject.db.session() as session:
            assert [load.taken for load in order_loads(session, study_id, 6)] == [1, 0, 0, 0, 0, 0]  # "next" only

        # The researcher sees the figures: the dashboard's list, the counts and the export.
        rows = client.get("/api/v1/admin/studies/small/participants", headers=admin_headers()).json()
        slow = next(row for row in rows if row["external_id"] == "slow")
        assert (slow["status"], slow["screening_round_trip_ms"], slow["screening_throughput_mbit_s"]) == (
            "screened_out",
            450.0,
            0.4,
        )
        assert (slow["screening_viewport"], slow["screening_touch_only"]) == ("1280 x 720", False)
        assert slow["screening_failed"] == "round_trip,throughput"
        detail = client.get("/api/v1/admin/studies/small", headers=admin_headers()).json()
        assert detail["participants"]["screened_out"] == 1 and detail["participants"]["active"] == 1
        assert [(o["screened_out"], o["active"]) for o in detail["orders"]] == [(1, 1)] + [(0, 0)] * 5
        csv = client.get("/api/v1/admin/studies/small/export/participants?format=csv", headers=admin_headers())
        table = pa_csv.read_csv(io.BytesIO(csv.content))
        exported = dict(zip(table.column("external_id").to_pylist(), table.to_pylist(), strict=True))
        assert exported["slow"]["status"] == "screened_out"
        assert exported["slow"]["screening_round_trip_ms"] == 450.0
        assert exported["slow"]["screening_throughput_mbit_s"] == 0.4
        assert exported["slow"]["screening_failed"] == "round_trip,throughput"

        # The analysis reads the study as the researcher's report does: the screened-out participant's pending
        # episode rows are in the data, and in no measure.
        data = load_study(database_url, "small")
        participants = data["participants"].set_index("external_id")
        slow_id, slow_public = participants.loc["slow", "id"], participants.loc["slow", "public_id"]
        pending = data["episodes"][data["episodes"]["participant_id"] == slow_id]
        assert len(pending) > 0 and set(pending["status"]) == {"pending"}
        assert slow_public not in set(study_episodes(data)["participant"])
        assert slow_public not in set(participant_metrics(data)["participant"])
    finally:
        app.state.interject.db.dispose()


@pytest.mark.parametrize(
    ("change", "failed"),
    [
        ({"touch_only": True}, ["touch_only"]),
        ({"viewport_width_px": 390, "viewport_height_px": 844}, ["viewport"]),
        ({"round_trip_ms": 200.5}, ["round_trip"]),
        ({"throughput_mbit_s": 0.99}, ["throughput"]),
        ({"round_trip_ms": 200.0, "throughput_mbit_s": 1.0, "viewport_width_px": 800}, []),  # the limits pass
    ],
)
def test_each_requirement_is_checked_on_its_own(client: TestClient, change: dict, failed: list[str]):
    headers = _consented(client, "p")
    state = client.post(REPORT, json={**GOOD, **change}, headers=headers).json()
    assert state["status"] == ("screened_out" if failed else "active")
    assert (state["screened_out"] or {"failed": []})["failed"] == failed


def test_touch_only_devices_pass_where_the_protocol_allows_them(tmp_path: Path):
    app = _app(tmp_path, text=SMALL_STUDY + "screening: {allow_touch_only: true}\n")
    client = TestClient(app)
    headers = _consented(client, "phone")
    phone = {**GOOD, "viewport_width_px": 390, "viewport_height_px": 664, "touch_only": True}
    assert client.post(REPORT, json=phone, headers=headers).json()["current_page_id"] == "instructions-1"
    assert _participant(app, "phone").screening_touch_only is True
    app.state.interject.db.dispose()


def test_an_anonymous_participant_is_not_sent_to_prolific(tmp_path: Path):
    text = SMALL_STUDY.replace("anonymous: false", "anonymous: true") + "screening: {}\n"
    app = _app(tmp_path, text=text)
    client = TestClient(app)
    headers = bearer(client.post("/api/v1/studies/small/entries", json={}).json()["token"])
    client.post("/api/v1/participant/consent", json={"agree": True}, headers=headers).raise_for_status()
    screened = client.post(REPORT, json=BAD_NETWORK, headers=headers).json()["screened_out"]
    assert (screened["prolific"], screened["return_url"]) == (False, None)
    app.state.interject.db.dispose()


MALFORMED = [
    ({**GOOD, "round_trip_ms": -1.0}, 422),
    ({**GOOD, "round_trip_ms": 1e9}, 422),
    ({**GOOD, "throughput_mbit_s": -0.5}, 422),
    ({**GOOD, "throughput_mbit_s": 2e6}, 422),
    ({**GOOD, "round_trip_ms": "35"}, 422),
    ({**GOOD, "viewport_width_px": 0}, 422),
    ({**GOOD, "viewport_width_px": 1280.5}, 422),
    ({**GOOD, "viewport_height_px": True}, 422),
    ({**GOOD, "viewport_height_px": 10**20}, 422),
    ({**GOOD, "touch_only": "yes"}, 422),
    ({**GOOD, "touch_only": 1}, 422),
    ({**GOOD, "passed": True}, 422),  # the server decides, not the browser
    ({key: value for key, value in GOOD.items() if key != "throughput_mbit_s"}, 422),
    ([GOOD], 422),
]


@pytest.mark.parametrize(("body", "status"), MALFORMED)
def test_malformed_reports_get_a_clear_4xx_and_store_nothing(
    client: TestClient, app: FastAPI, body: object, status: int
):
    headers = _consented(client, "p")
    response = client.post(REPORT, json=body, headers=headers)
    assert response.status_code == status
    assert response.json()["error"] and response.json()["detail"]
    stored = _participant(app, "p")
    assert (stored.screened_at, stored.screening_round_trip_ms, stored.status) == (None, None, ParticipantStatus.ACTIVE)
    assert stored.page_index == 1


@pytest.mark.parametrize("raw", ['{"round_trip_ms": NaN', "not json", '{"round_trip_ms": Infinity}'])
def test_unparsable_or_non_finite_reports_are_refused(client: TestClient, app: FastAPI, raw: str):
    headers = {**_consented(client, "p"), "Content-Type": "application/json"}
    nan_report = raw.replace('{"round_trip_ms": NaN', '{"round_trip_ms": NaN, "throughput_mbit_s": 5}')
    response = client.post(REPORT, content=nan_report, headers=headers)
    assert response.status_code in {400, 422} and response.json()["error"]
    assert _participant(app, "p").screened_at is None
    full = {**GOOD, "round_trip_ms": "NaN"}
    body = str(full).replace("'NaN'", "NaN").replace("'", '"').replace("False", "false")
    assert client.post(REPORT, content=body, headers=headers).status_code == 422
    assert _participant(app, "p").screened_at is None


def test_a_report_before_consent_or_in_a_study_without_a_check_is_refused(client: TestClient, tmp_path: Path):
    entered = client.post("/api/v1/studies/small/entries", json={"prolific_pid": "early", "study_id": "STUDY1"})
    early = client.post(REPORT, json=GOOD, headers=bearer(entered.json()["token"]))
    assert early.status_code == 409 and early.json()["error"] == "page_not_current"

    plain = _app(tmp_path / "plain", text=SMALL_STUDY)
    other = TestClient(plain)
    token = other.post("/api/v1/studies/small/entries", json={"prolific_pid": "x", "study_id": "STUDY1"}).json()
    headers = bearer(token["token"])
    other.post("/api/v1/participant/consent", json={"agree": True}, headers=headers).raise_for_status()
    absent = other.post(REPORT, json=GOOD, headers=headers)
    assert absent.status_code == 404 and absent.json()["error"] == "page_not_found"
    assert [p["id"] for p in token["state"]["pages"][:2]] == ["consent", "instructions-1"]
    plain.state.interject.db.dispose()


def test_ping_and_download_need_a_participant_token_and_have_a_budget(tmp_path: Path):
    app = _app(tmp_path, rate_limit_screening="4/minute")
    client = TestClient(app)
    for route in (PING, DOWNLOAD):
        assert client.get(route).status_code == 401
        assert client.get(route, headers=bearer("x" * 43)).json()["error"] == "unknown_token"
        assert client.get(route, headers=admin_headers()).status_code == 401  # the admin token is not a participant
    headers = _consented(client, "p")
    for route in (PING, PING, PING, DOWNLOAD):
        assert client.get(route, headers=headers).status_code == 200
    for route in (PING, DOWNLOAD):
        refused = client.get(route, headers=headers)
        assert refused.status_code == 429 and refused.json()["error"] == "too_many_checks"
        assert int(refused.headers["Retry-After"]) >= 1
    other = _consented(client, "q")  # the budget is per participant
    assert client.get(PING, headers=other).status_code == 200
    app.state.interject.db.dispose()
