"""The bad-input catalogue (issue 15): every case is sent to a live ``interject serve`` (uvicorn) on SQLite and on
PostgreSQL, and must get its status or close code, and leave the stored data as it was.

Each case names its client address: the server counts entries and failed authentications per address, so every
case (and every participant a case prepares) connects from an address of its own in 127.0.0.0/8. A case
prepares what it needs (participants, drives), then the stored data is read, the attack is sent, and the data
is read again. Cases whose point is what gets stored (normalised text, a bounded response time) say what must
have changed instead. ``problem`` names the issue's numbered problem a case proves (problem 8 is checked at
start, in test_hardening.py).
"""

from __future__ import annotations

import csv
import io
import json
import socket
import ssl
import time
import zipfile
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import select
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from backend.server.db.models import Base, ClientEvent, Episode, Query, SurveyAnswer
from backend.server.db.models import Participant as DbParticipant
from tests.server.conftest import ADMIN_TOKEN, throwaway_postgres
from tests.server.live import LiveServer
from tests.server.stream_client import stream_path

pytestmark = pytest.mark.slow

HOSTILE_STUDY = """\
slug: hostile
title: Hostile study
conditions:
  - {id: cond_alpha, method: random, p: 0.9}
episodes: {per_condition: 2, duration_s: 3, seeds: [6, 7], countdown_s: 0}
entry: {prolific: true, prolific_study_id: HOSTILE1, links: true, anonymous: true}
consent: {text: Please agree.}
pre_survey:
  title: About you
  items:
    - {id: speed, kind: number, text: "Speed?", min: 20, max: 30}
    - {id: age, kind: number, text: "Age?", min: 18, max: 99, integer: true}
    - id: priority
      kind: choice
      text: Lane or speed?
      options: [{value: lane, label: Lane}, {value: speed, label: Speed}]
    - {id: nickname, kind: text, text: "A nickname?", max_length: 200}
block_survey:
  title: About this car
  items: [{id: drove_well, kind: likert, text: It drove well.}]
final_survey:
  title: End
  items: [{id: comments, kind: text, text: "Comments?", required: false}]
"""

LIMITS = {
    "INTERJECT_RATE_LIMIT_ENTRIES": "3/minute",
    "INTERJECT_RATE_LIMIT_FAILED_AUTH": "5/minute",
    "INTERJECT_RATE_LIMIT_EVENTS": "60/minute",
    "INTERJECT_SESSION_TAKEOVER_AFTER_S": "600",
    "INTERJECT_REQUEST_HEADER_TIMEOUT_S": "0.5",
    "INTERJECT_REQUEST_BODY_TIMEOUT_S": "0.5",
    "INTERJECT_WS_AUTH_TIMEOUT_S": "0.5",
    "INTERJECT_EPISODE_WORKERS": "1",
    "PYTHONUNBUFFERED": "1",
}
GOOD_PRE_SURVEY = {"speed": 25, "age": 40, "priority": "lane", "nickname": "kim"}
HUGE = "1" + "0" * 400
VOLATILE_COLUMNS = {"episodes": {"lease_owner", "lease_expires_at", "attempts"}}
"""Lease bookkeeping that every accepted connection moves (its claim counts an attempt, renewals, the release):
a case's socket is refused a message after the connection itself was rightly accepted."""
OPERATIONAL_TABLES = {"episode_lease_events"}

_TLS = ssl.create_default_context()
"""One TLS context for every client (never used on plain http, but building one per client costs a quarter second)."""

_addresses = (f"127.{a}.{b}.{c}" for a in range(10, 250) for b in range(256) for c in range(1, 255))


def fresh_address() -> str:
    """A loopback address no other client of this test process has used."""
    return next(_addresses)


# ---- the live servers ------------------------------------------------------------------------------------


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def server(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory, dev_model_dir: Path
) -> Iterator[LiveServer]:
    """One server per database for the whole catalogue (the cases keep out of each other's way by address)."""
    folder = tmp_path_factory.mktemp(f"hostile-{request.param}")
    protocol = folder / "hostile.yaml"
    protocol.write_text(HOSTILE_STUDY, encoding="utf-8")
    with throwaway_postgres() if request.param == "postgresql" else _sqlite(folder) as url:
        live = LiveServer(protocol, url, folder / "var", dev_model_dir, folder / "server.log", env=LIMITS)
        live.start()
        try:
            yield live
        finally:
            live.stop()


@contextmanager
def _sqlite(folder: Path) -> Iterator[str]:
    yield f"sqlite:///{folder / 'hostile.sqlite3'}"


# ---- what a case can do -----------------------------------------------------------------------------------


@dataclass
class Participant:
    token: str
    participant_id: str
    state: dict[str, Any]
    address: str

    @property
    def headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}

    def page(self, page_id: str) -> dict[str, Any]:
        return next(p for p in self.state["pages"] if p["id"] == page_id)


@dataclass
class Harness:
    """One case's view of the server: clients at chosen addresses, participants, drives, the stored data."""

    server: LiveServer
    _clients: list[httpx.Client] = field(default_factory=list)

    def http(self, address: str | None = None) -> httpx.Client:
        transport = httpx.HTTPTransport(local_address=address or fresh_address(), verify=_TLS)
        client = httpx.Client(base_url=self.server.url, transport=transport, timeout=30)
        self._clients.append(client)
        return client

    def admin(self) -> httpx.Client:
        client = self.http("127.0.0.1")
        client.headers["Authorization"] = f"Bearer {ADMIN_TOKEN}"
        return client

    def close(self) -> None:
        for client in self._clients:
            client.close()

    def enter(self, body: dict[str, Any] | None = None, address: str | None = None) -> Participant:
        address = address or fresh_address()
        response = self.http(address).post("/api/v1/studies/hostile/entries", json=body or {})
        assert response.status_code == 200, response.text
        entry = response.json()
        return Participant(entry["token"], entry["state"]["participant_id"], entry["state"], address)

    def at_pre_survey(self, body: dict[str, Any] | None = None) -> Participant:
        person = self.enter(body)
        response = self.http(person.address).post(
            "/api/v1/participant/consent", json={"agree": True}, headers=person.headers
        )
        assert response.status_code == 200, response.text
        person.state = response.json()
        return person

    def at_first_drive(self, pre_survey: dict[str, Any] | None = None) -> Participant:
        person = self.at_pre_survey()
        response = self.http(person.address).post(
            "/api/v1/participant/surveys/pre-survey",
            json={"answers": pre_survey or GOOD_PRE_SURVEY},
            headers=person.headers,
        )
        assert response.status_code == 200, response.text
        person.state = response.json()
        assert person.state["current_page_id"] == "block-1-episode-1"
        return person

    def link_code(self) -> str:
        response = self.admin().post("/api/v1/admin/studies/hostile/links", json={"count": 1})
        assert response.status_code == 201, response.text
        return response.json()["links"][0]["code"]

    def socket(self, episode_id: str, address: str | None = None) -> ClientConnection:
        return connect(
            self.server.ws_url + stream_path(episode_id),
            open_timeout=30,
            max_size=2**22,
            source_address=(address or fresh_address(), 0),
        )

    def snapshot(self) -> dict[str, list[tuple]]:
        """Every row of every table but the lease history, without the lease's moving columns."""
        assert self.server.database is not None
        rows: dict[str, list[tuple]] = {}
        with self.server.database.session() as session:
            for table in Base.metadata.sorted_tables:
                if table.name in OPERATIONAL_TABLES:
                    continue
                columns = [c for c in table.columns if c.name not in VOLATILE_COLUMNS.get(table.name, set())]
                query = select(*columns).order_by(*table.primary_key.columns)
                rows[table.name] = [tuple(row) for row in session.execute(query).all()]
        return rows

    def wait_released(self, episode_id: str) -> None:
        """Wait until no connection holds the episode any more (so nothing of this case writes later)."""
        assert self.server.database is not None
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            with self.server.database.session() as session:
                owner = session.scalars(select(Episode.lease_owner).where(Episode.public_id == episode_id)).one()
            if owner is None:
                return
            time.sleep(0.05)
        raise AssertionError(f"episode {episode_id} is still leased")


Outcome = tuple[int, str | None]


def http_outcome(response: httpx.Response) -> Outcome:
    """Status and error code of a response (every 4xx must be the JSON error shape)."""
    if response.status_code < 400:
        return response.status_code, None
    body = response.json()
    assert body["detail"], body
    return response.status_code, body["error"]


def closed(ws: ClientConnection) -> Outcome:
    """Read until the server closes; its close code and the code word of its reason."""
    try:
        while True:
            ws.recv(timeout=30)
    except ConnectionClosed as exc:
        if exc.rcvd is None:
            raise AssertionError("the server dropped the socket without a close frame") from exc
        reason = exc.rcvd.reason
        assert ":" in reason and reason.split(":", 1)[1].strip(), reason  # a detail follows the code
        return exc.rcvd.code, reason.split(":")[0]


def after_hello(ws: ClientConnection, token: str) -> dict[str, Any]:
    ws.send(json.dumps({"type": "auth", "token": token}))
    hello = json.loads(ws.recv(timeout=30))
    assert hello["type"] == "hello", hello
    return hello


def next_error(ws: ClientConnection) -> Outcome:
    """The next ``error`` message (frames and other messages are skipped)."""
    while True:
        message = ws.recv(timeout=30)
        if isinstance(message, str) and (body := json.loads(message))["type"] == "error":
            return body["status"], body["error"]


def until_query(ws: ClientConnection) -> dict[str, Any]:
    """Start the drive and return its first query once both previews have arrived."""
    ws.send(json.dumps({"type": "start"}))
    query: dict[str, Any] | None = None
    previews = 0
    while True:
        message = ws.recv(timeout=60)
        if isinstance(message, bytes):
            previews += message[1] in (1, 2)
        else:
            body = json.loads(message)
            assert body["type"] != "episode_end", "the drive ended without a question"
            if body["type"] == "query":
                query = body
        if query is not None and previews >= query["left"]["preview_frames"] + query["right"]["preview_frames"]:
            return query


def raw_http(server: LiveServer, head: bytes, wait_s: float = 5.0) -> bytes:
    """Send ``head`` on a raw socket and read until the server closes it."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=wait_s, source_address=(fresh_address(), 0)) as s:
        s.sendall(head)
        received = b""
        while chunk := s.recv(65536):
            received += chunk
        return received


# ---- the catalogue ----------------------------------------------------------------------------------------

Prepare = Callable[[Harness], Any]
Attack = Callable[[Harness, Any], Outcome]
Check = Callable[[Harness, Any, dict[str, list[tuple]], dict[str, list[tuple]]], None]


@dataclass(frozen=True)
class Case:
    name: str
    attack: Attack
    expected: Outcome
    prepare: Prepare = lambda h: None
    check: Check | None = None
    """For cases whose point is what is stored; otherwise the stored data must be unchanged."""
    problem: int | None = None


CASES: list[Case] = []


def case(name: str, expected: Outcome, *, prepare: Prepare | None = None, check: Check | None = None, problem=None):
    def register(attack: Attack) -> Attack:
        CASES.append(Case(name, attack, expected, prepare or (lambda h: None), check, problem))
        return attack

    return register


def survey(h: Harness, person: Participant, answers: Any, page: str = "pre-survey") -> Outcome:
    return http_outcome(
        h.http(person.address).post(
            f"/api/v1/participant/surveys/{page}", json={"answers": answers}, headers=person.headers
        )
    )


def raw_survey(h: Harness, person: Participant, body: bytes, page: str = "pre-survey") -> Outcome:
    headers = {**person.headers, "Content-Type": "application/json"}
    return http_outcome(
        h.http(person.address).post(f"/api/v1/participant/surveys/{page}", content=body, headers=headers)
    )


def events(h: Harness, person: Participant, batch: list[dict[str, Any]]) -> Outcome:
    return http_outcome(
        h.http(person.address).post("/api/v1/participant/events", json={"events": batch}, headers=person.headers)
    )


def event(index: int, **extra: Any) -> dict[str, Any]:
    return {"event_id": f"e{index}", "kind": "focus", **extra}


def at_pre_survey(h: Harness) -> Participant:
    return h.at_pre_survey()


# -- problem 1: formula injection in exports (and control characters) --


def _export_cell(h: Harness, person: Participant, item: str, response: httpx.Response) -> str:
    """The CSV cell of ``person``'s answer to ``item`` in an export of survey_answers."""
    with h.server.database.session() as session:  # type: ignore[union-attr]
        answer_id = session.scalars(
            select(SurveyAnswer.id)
            .join(DbParticipant, DbParticipant.id == SurveyAnswer.participant_id)
            .where(DbParticipant.public_id == person.participant_id, SurveyAnswer.item_id == item)
        ).one()
    rows = csv.DictReader(io.StringIO(response.text))
    return next(row["value_text"] for row in rows if int(row["id"]) == answer_id)


for trigger, text in [
    ("=", '=HYPERLINK("http://evil.example/?x="&A1,"details")'),
    ("+", "+1+cmd|' /C calc'!A0"),
    ("-", "-2+3+cmd|' /C calc'!A0"),
    ("@", "@SUM(1+9)*cmd|' /C calc'!A0"),
]:

    def _prepare(h: Harness, text: str = text) -> Participant:
        return h.at_first_drive({**GOOD_PRE_SURVEY, "nickname": text})

    def _attack(h: Harness, person: Participant, text: str = text) -> Outcome:
        response = h.admin().get("/api/v1/admin/studies/hostile/export/survey_answers", params={"format": "csv"})
        cell = _export_cell(h, person, "nickname", response)
        assert cell == "'" + text, cell  # neutralised: a spreadsheet shows it as text
        return http_outcome(response)

    case(f"export_neutralises_{trigger}_formulas", (200, None), prepare=_prepare, problem=1)(_attack)


def _prepare_nul(h: Harness) -> Participant:
    return h.at_first_drive({**GOOD_PRE_SURVEY, "nickname": "=1+1\x00\x07 ok"})


@case("export_in_the_bundle_strips_control_characters_and_neutralises", (200, None), prepare=_prepare_nul, problem=1)
def _bundle(h: Harness, person: Participant) -> Outcome:
    response = h.admin().get("/api/v1/admin/studies/hostile/export.zip")
    with zipfile.ZipFile(io.BytesIO(response.content)) as archive:
        text = archive.read("csv/survey_answers.csv").decode()
    assert '"\'=1+1 ok"' in text and "\x00" not in text and "\x07" not in text
    return http_outcome(response)


# -- problem 2: huge numbers --


@case("survey_number_of_400_digits", (422, "invalid_input"), prepare=at_pre_survey, problem=2)
def _huge_number(h: Harness, person: Participant) -> Outcome:
    body = '{"answers": {"speed": %s, "age": 40, "priority": "lane", "nickname": "k"}}'.replace("%s", HUGE)
    return raw_survey(h, person, body.encode())


@case("survey_integer_of_400_digits", (422, "invalid_input"), prepare=at_pre_survey, problem=2)
def _huge_integer(h: Harness, person: Participant) -> Outcome:
    body = '{"answers": {"speed": 25, "age": -%s, "priority": "lane", "nickname": "k"}}'.replace("%s", HUGE)
    return raw_survey(h, person, body.encode())


@case("survey_number_of_5000_digits", (400, "malformed_body"), prepare=at_pre_survey, problem=2)
def _huger_number(h: Harness, person: Participant) -> Outcome:
    body = '{"answers": {"speed": 1%s, "age": 40, "priority": "lane", "nickname": "k"}}'.replace("%s", "0" * 5000)
    return raw_survey(h, person, body.encode())


@case("event_detail_integer_of_400_digits", (422, "invalid_input"), prepare=at_pre_survey, problem=2)
def _huge_detail(h: Harness, person: Participant) -> Outcome:
    body = ('{"events": [{"event_id": "e1", "kind": "focus", "detail": {"n": %s}}]}'.replace("%s", HUGE)).encode()
    headers = {**person.headers, "Content-Type": "application/json"}
    return http_outcome(h.http(person.address).post("/api/v1/participant/events", content=body, headers=headers))


# -- problem 3: NUL bytes (and other text both databases must store alike) --


def _stored_nickname(h: Harness, person: Participant) -> str:
    with h.server.database.session() as session:  # type: ignore[union-attr]
        rows = session.execute(select(SurveyAnswer.value_text).where(SurveyAnswer.item_id == "nickname")).all()
    return rows[-1][0]


def _normalised(expected: str) -> Check:
    def check(h: Harness, person: Participant, before: dict, after: dict) -> None:
        assert len(after["survey_answers"]) == len(before["survey_answers"]) + 4
        assert _stored_nickname(h, person) == expected

    return check


@case(
    "survey_text_with_a_nul_byte_is_stored_without_it",
    (200, None),
    prepare=at_pre_survey,
    check=_normalised("ab"),
    problem=3,
)
def _nul_text(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {**GOOD_PRE_SURVEY, "nickname": "a\x00b"})


@case(
    "survey_text_is_stored_nfc_without_controls",
    (200, None),
    prepare=at_pre_survey,
    check=_normalised("café x"),
    problem=3,
)
def _nfc_text(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {**GOOD_PRE_SURVEY, "nickname": "cafe\u0301 \x1b\x7fx"})


@case("survey_text_of_control_characters_only_is_no_answer", (422, "invalid_answers"), prepare=at_pre_survey, problem=3)
def _control_only(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {**GOOD_PRE_SURVEY, "nickname": "\x00\x01\x02"})


@case("survey_text_with_a_lone_surrogate", (422, "invalid_input"), prepare=at_pre_survey, problem=3)
def _surrogate(h: Harness, person: Participant) -> Outcome:
    return raw_survey(h, person, b'{"answers": {"speed": 25, "age": 40, "priority": "lane", "nickname": "a\\ud800"}}')


@case("event_detail_nan", (422, "invalid_input"), prepare=at_pre_survey, problem=3)
def _nan_detail(h: Harness, person: Participant) -> Outcome:
    body = b'{"events": [{"event_id": "e1", "kind": "focus", "detail": {"n": NaN}}]}'
    headers = {**person.headers, "Content-Type": "application/json"}
    return http_outcome(h.http(person.address).post("/api/v1/participant/events", content=body, headers=headers))


def _one_more_event(h: Harness, person: Participant, before: dict, after: dict) -> None:
    assert len(after["client_events"]) == len(before["client_events"]) + 1
    with h.server.database.session() as session:  # type: ignore[union-attr]
        detail = session.scalars(
            select(ClientEvent.detail)
            .join(DbParticipant, DbParticipant.id == ClientEvent.participant_id)
            .where(DbParticipant.public_id == person.participant_id)
        ).one()
    assert detail == {"key": "value"}  # NUL removed from the key and the value


@case("event_detail_with_nul_bytes_is_stored_without_them", (200, None), prepare=at_pre_survey, check=_one_more_event)
def _nul_detail(h: Harness, person: Participant) -> Outcome:
    return events(h, person, [event(1, detail={"key\x00": "val\x00ue"})])


# -- problem 4: taking over a session by re-entering --


def _live_link_participant(h: Harness) -> tuple[Participant, str]:
    code = h.link_code()
    return h.enter({"link_code": code}), code


@case("reentry_with_a_used_link_code_while_live", (409, "session_active"), prepare=_live_link_participant, problem=4)
def _reenter_code(h: Harness, prepared: tuple[Participant, str]) -> Outcome:
    person, code = prepared
    outcome = http_outcome(h.http().post("/api/v1/studies/hostile/entries", json={"link_code": code}))
    assert h.http(person.address).get("/api/v1/participant/state", headers=person.headers).status_code == 200
    return outcome


def _live_prolific_participant(h: Harness) -> str:
    pid = f"pid{time.monotonic_ns()}"
    h.enter({"prolific_pid": pid, "study_id": "HOSTILE1", "session_id": "s1"})
    return pid


@case(
    "reentry_with_the_same_prolific_id_while_live",
    (409, "session_active"),
    prepare=_live_prolific_participant,
    problem=4,
)
def _reenter_prolific(h: Harness, pid: str) -> Outcome:
    body = {"prolific_pid": pid, "study_id": "HOSTILE1", "session_id": "s2"}
    return http_outcome(h.http().post("/api/v1/studies/hostile/entries", json=body))


def _live_link_participant_and_another(h: Harness) -> tuple[Participant, str, Participant]:
    person, code = _live_link_participant(h)
    return person, code, h.enter()


@case(
    "reentry_with_someone_elses_token_as_proof",
    (409, "session_active"),
    prepare=_live_link_participant_and_another,
    problem=4,
)
def _reenter_wrong_proof(h: Harness, prepared: tuple[Participant, str, Participant]) -> Outcome:
    _, code, other = prepared
    body = {"link_code": code, "resume_token": other.token}
    return http_outcome(h.http().post("/api/v1/studies/hostile/entries", json=body))


def _resumed_with_proof(h: Harness, prepared: tuple[Participant, str], before: dict, after: dict) -> None:
    person, _ = prepared
    assert h.http(person.address).get("/api/v1/participant/state", headers=person.headers).status_code == 401
    assert len(after["participants"]) == len(before["participants"])  # the same participant, a new token


@case(
    "reentry_with_the_browsers_token_resumes",
    (200, None),
    prepare=_live_link_participant,
    check=_resumed_with_proof,
    problem=4,
)
def _reenter_with_proof(h: Harness, prepared: tuple[Participant, str]) -> Outcome:
    person, code = prepared
    body = {"link_code": code, "resume_token": person.token}
    response = h.http().post("/api/v1/studies/hostile/entries", json=body)
    assert response.json()["resumed"] is True
    return http_outcome(response)


@case("prolific_entry_without_the_study_id", (422, "wrong_prolific_study"), problem=4)
def _no_study_id(h: Harness, _: None) -> Outcome:
    return http_outcome(h.http().post("/api/v1/studies/hostile/entries", json={"prolific_pid": "inventedpid"}))


@case("prolific_entry_with_another_study_id", (422, "wrong_prolific_study"), problem=4)
def _other_study_id(h: Harness, _: None) -> Outcome:
    body = {"prolific_pid": "inventedpid", "study_id": "SOMEOTHERSTUDY"}
    return http_outcome(h.http().post("/api/v1/studies/hostile/entries", json=body))


@case("link_codes_never_reach_the_access_log", (200, None), problem=4)
def _code_in_log(h: Harness, _: None) -> Outcome:
    secret = f"Secret{time.monotonic_ns()}Code"
    response = h.http().get(f"/api/v1/studies/hostile?code={secret}&PROLIFIC_PID=p{secret}")
    deadline = time.monotonic() + 10
    while "GET /api/v1/studies/hostile?code=[redacted]" not in h.server.log.read_text():
        assert time.monotonic() < deadline, "the access log line never appeared"
        time.sleep(0.05)
    assert secret not in h.server.log.read_text()
    return http_outcome(response)


def _one_new_link(h: Harness, _: None, before: dict, after: dict) -> None:
    assert len(after["entry_links"]) == len(before["entry_links"]) + 1
    assert {k: v for k, v in after.items() if k != "entry_links"} == {
        k: v for k, v in before.items() if k != "entry_links"
    }


@case("generated_links_carry_the_code_in_the_fragment", (201, None), check=_one_new_link, problem=4)
def _fragment_links(h: Harness, _: None) -> Outcome:
    response = h.admin().post("/api/v1/admin/studies/hostile/links", json={"count": 1})
    link = response.json()["links"][0]
    assert link["url"].endswith(f"/s/hostile#code={link['code']}") and "?" not in link["url"]
    return http_outcome(response)


# -- problem 5: no limits --


def _three_entries(h: Harness) -> str:
    address = fresh_address()
    for _ in range(3):
        h.enter(address=address)
    return address


@case(
    "fourth_anonymous_entry_from_one_address_in_a_minute", (429, "too_many_entries"), prepare=_three_entries, problem=5
)
def _entry_flood(h: Harness, address: str) -> Outcome:
    response = h.http(address).post("/api/v1/studies/hostile/entries", json={})
    assert int(response.headers["Retry-After"]) >= 1
    return http_outcome(response)


def _sixty_events(h: Harness) -> Participant:
    person = h.at_pre_survey()
    assert events(h, person, [event(i) for i in range(60)]) == (200, None)
    return person


@case("events_past_the_participants_rate", (429, "too_many_events"), prepare=_sixty_events, problem=5)
def _event_flood(h: Harness, person: Participant) -> Outcome:
    return events(h, person, [event(100)])


@case("resent_events_past_the_rate_are_duplicates_not_refusals", (200, None), prepare=_sixty_events)
def _event_resend(h: Harness, person: Participant) -> Outcome:
    return events(h, person, [event(5)])


def _five_failed_tokens(h: Harness) -> Participant:
    person = h.enter()
    for index in range(5):
        response = h.http(person.address).get(
            "/api/v1/participant/state", headers={"Authorization": f"Bearer x{index}"}
        )
        assert response.status_code == 401
    return person


@case(
    "valid_token_after_five_failed_ones_from_that_address",
    (429, "too_many_failed_attempts"),
    prepare=_five_failed_tokens,
    problem=5,
)
def _failed_auth_flood(h: Harness, person: Participant) -> Outcome:
    return http_outcome(h.http(person.address).get("/api/v1/participant/state", headers=person.headers))


def _five_failed_admin_tokens(h: Harness) -> str:
    address = fresh_address()
    for index in range(5):
        response = h.http(address).get("/api/v1/admin/studies", headers={"Authorization": f"Bearer guess{index}"})
        assert response.status_code == 401
    return address


@case(
    "admin_token_after_five_wrong_ones_from_that_address",
    (429, "too_many_failed_attempts"),
    prepare=_five_failed_admin_tokens,
    problem=5,
)
def _admin_flood(h: Harness, address: str) -> Outcome:
    headers = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
    return http_outcome(h.http(address).get("/api/v1/admin/studies", headers=headers))


def _five_unknown_codes(h: Harness) -> tuple[str, str]:
    address = fresh_address()
    for index in range(5):
        response = h.http(address).post("/api/v1/studies/hostile/entries", json={"link_code": f"guessed-code-{index}"})
        assert response.status_code == 404
    return address, h.link_code()


@case(
    "link_code_after_five_unknown_ones_from_that_address",
    (429, "too_many_failed_attempts"),
    prepare=_five_unknown_codes,
    problem=5,
)
def _code_flood(h: Harness, prepared: tuple[str, str]) -> Outcome:
    address, code = prepared
    return http_outcome(h.http(address).post("/api/v1/studies/hostile/entries", json={"link_code": code}))


def _five_failed_socket_tokens(h: Harness) -> tuple[Participant, str]:
    person = h.at_first_drive()
    episode = person.state["pages"][person.state["page_index"]]["episode_id"]
    for index in range(5):
        with h.socket(episode, person.address) as ws:
            ws.send(json.dumps({"type": "auth", "token": f"forged{index}"}))
            assert closed(ws)[0] == 4401
    return person, episode


@case(
    "socket_token_after_five_forged_ones_from_that_address",
    (4429, "too_many_failed_attempts"),
    prepare=_five_failed_socket_tokens,
    problem=5,
)
def _socket_flood(h: Harness, prepared: tuple[Participant, str]) -> Outcome:
    person, episode = prepared
    with h.socket(episode, person.address) as ws:
        ws.send(json.dumps({"type": "auth", "token": person.token}))
        return closed(ws)


def _status_of(raw: bytes) -> Outcome:
    head, _, body = raw.partition(b"\r\n\r\n")
    status = int(head.split(b" ")[1])
    return status, json.loads(body)["error"]


@case("request_headers_that_never_end", (408, "request_timeout"), problem=5)
def _slow_headers(h: Harness, _: None) -> Outcome:
    return _status_of(raw_http(h.server, b"POST /api/v1/studies/hostile/entries HTTP/1.1\r\nHost: x\r\n"))


@case("request_body_that_never_ends", (408, "request_timeout"), problem=5)
def _slow_body(h: Harness, _: None) -> Outcome:
    head = b"POST /api/v1/studies/hostile/entries HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
    return _status_of(raw_http(h.server, head + b'Content-Length: 100\r\n\r\n{"link'))


@case("an_idle_connection_is_closed", (408, "request_timeout"), problem=5)
def _idle_connection(h: Harness, _: None) -> Outcome:
    return _status_of(raw_http(h.server, b""))


# -- problem 6: security headers, no CDN --


def _secured(response: httpx.Response) -> Outcome:
    headers = response.headers
    assert "frame-ancestors 'none'" in headers["Content-Security-Policy"]
    assert "script-src 'self';" in headers["Content-Security-Policy"]
    assert headers["X-Frame-Options"] == "DENY"
    assert headers["X-Content-Type-Options"] == "nosniff"
    assert headers["Referrer-Policy"] == "no-referrer"
    return http_outcome(response) if response.status_code >= 400 else (response.status_code, None)


@case("security_headers_on_the_dashboard", (200, None), problem=6)
def _admin_headers(h: Harness, _: None) -> Outcome:
    response = h.http().get("/admin")
    assert response.status_code in (200, 503), response.status_code  # 503: no frontend build on this machine
    _secured(httpx.Response(200, headers=response.headers))
    return 200, None


@case("security_headers_and_no_store_on_the_api", (200, None), problem=6)
def _api_headers(h: Harness, _: None) -> Outcome:
    response = h.http().get("/api/v1/studies/hostile")
    assert response.headers["Cache-Control"] == "no-store"
    return _secured(response)


@case("security_headers_on_errors", (404, "study_not_found"), problem=6)
def _error_headers(h: Harness, _: None) -> Outcome:
    return _secured(h.http().get("/api/v1/studies/nope"))


@case("no_swagger_ui_from_a_cdn", (404, "not_found"), problem=6)
def _no_docs(h: Harness, _: None) -> Outcome:
    response = h.http().get("/docs")
    assert "cdn" not in response.text
    return _secured(response)


# -- problem 7: response times chosen by the client --


def _query_open(h: Harness) -> dict[str, Any]:
    person = h.at_first_drive()
    episode = person.page("block-1-episode-1")["episode_id"]
    sockets = ExitStack()
    ws = sockets.enter_context(h.socket(episode, person.address))
    after_hello(ws, person.token)
    return {"person": person, "episode": episode, "ws": ws, "sockets": sockets, "query": until_query(ws)}


def _bounded(h: Harness, prepared: dict[str, Any], before: dict, after: dict) -> None:
    with h.server.database.session() as session:  # type: ignore[union-attr]
        query = session.scalars(
            select(Query)
            .join(Episode, Episode.id == Query.episode_id)
            .where(Episode.public_id == prepared["episode"], Query.status == "answered")
        ).one()
        server_ms = (query.answered_at - query.shown_at).total_seconds() * 1000
        assert 0 <= query.response_time_ms <= server_ms < 60_000, (query.response_time_ms, server_ms)


def _finish_socket(h: Harness, prepared: dict[str, Any]) -> None:
    prepared["sockets"].close()
    h.wait_released(prepared["episode"])


@case("answer_claiming_a_response_time_of_1e14_ms", (200, None), prepare=_query_open, check=_bounded, problem=7)
def _client_time(h: Harness, prepared: dict[str, Any]) -> Outcome:
    ws, query = prepared["ws"], prepared["query"]
    answer = {"type": "answer", "query_id": query["query_id"], "side": "left", "shown_at_ms": 0, "answered_at_ms": 1e14}
    ws.send(json.dumps(answer))
    while True:
        message = ws.recv(timeout=30)
        if isinstance(message, str) and json.loads(message)["type"] == "answer_ack":
            break
    _finish_socket(h, prepared)
    return 200, None


@case("answer_to_a_question_never_asked", (409, "query_not_open"), prepare=_query_open)
def _unknown_query(h: Harness, prepared: dict[str, Any]) -> Outcome:
    ws = prepared["ws"]
    ws.send(json.dumps({"type": "answer", "query_id": "q99-0", "side": "left", "shown_at_ms": 1, "answered_at_ms": 2}))
    outcome = next_error(ws)
    _finish_socket(h, prepared)
    return outcome


@case("answer_given_before_it_was_shown", (422, "invalid_message"), prepare=_query_open)
def _answer_before_shown(h: Harness, prepared: dict[str, Any]) -> Outcome:
    ws, query = prepared["ws"], prepared["query"]
    answer = {"type": "answer", "query_id": query["query_id"], "side": "left", "shown_at_ms": 9, "answered_at_ms": 1}
    ws.send(json.dumps(answer))
    outcome = next_error(ws)
    _finish_socket(h, prepared)
    return outcome


# -- problem 9: 405 with an empty Allow --


@case("method_not_allowed_names_the_allowed_ones", (405, "method_not_allowed"), problem=9)
def _allow(h: Harness, _: None) -> Outcome:
    response = h.http().delete("/api/v1/participant/state")
    assert response.headers["Allow"] == "GET", response.headers.get("Allow")
    return http_outcome(response)


@case("method_not_allowed_on_an_admin_route", (405, "method_not_allowed"), problem=9)
def _allow_admin(h: Harness, _: None) -> Outcome:
    response = h.admin().put("/api/v1/admin/studies/hostile", json={})
    assert response.headers["Allow"] == "GET, PATCH", response.headers.get("Allow")
    return http_outcome(response)


# -- authorisation across participants --


def _two_at_drives(h: Harness) -> tuple[Participant, Participant]:
    return h.at_first_drive(), h.at_first_drive()


@case("another_participants_episode", (404, "episode_not_found"), prepare=_two_at_drives)
def _other_episode(h: Harness, people: tuple[Participant, Participant]) -> Outcome:
    me, other = people
    episode = other.page("block-1-episode-1")["episode_id"]
    return http_outcome(h.http(me.address).get(f"/api/v1/participant/episodes/{episode}", headers=me.headers))


@case("an_event_naming_another_participants_episode", (404, "episode_not_found"), prepare=_two_at_drives)
def _other_episode_event(h: Harness, people: tuple[Participant, Participant]) -> Outcome:
    me, other = people
    return events(h, me, [event(1, episode_id=other.page("block-1-episode-1")["episode_id"])])


@case("another_participants_episode_socket", (4404, "episode_not_found"), prepare=_two_at_drives)
def _other_socket(h: Harness, people: tuple[Participant, Participant]) -> Outcome:
    me, other = people
    with h.socket(other.page("block-1-episode-1")["episode_id"], me.address) as ws:
        ws.send(json.dumps({"type": "auth", "token": me.token}))
        return closed(ws)


@case("participant_token_on_the_admin_api", (401, "unknown_token"), prepare=at_pre_survey)
def _participant_as_admin(h: Harness, person: Participant) -> Outcome:
    return http_outcome(h.http(person.address).get("/api/v1/admin/studies", headers=person.headers))


@case("admin_token_on_the_participant_api", (401, "unknown_token"))
def _admin_as_participant(h: Harness, _: None) -> Outcome:
    return http_outcome(h.admin().get("/api/v1/participant/state"))


@case("participant_route_without_a_token", (401, "missing_token"))
def _no_token(h: Harness, _: None) -> Outcome:
    return http_outcome(h.http().post("/api/v1/participant/consent", json={"agree": True}))


@case("basic_authentication_instead_of_a_bearer_token", (401, "missing_token"))
def _basic(h: Harness, _: None) -> Outcome:
    return http_outcome(h.http().get("/api/v1/admin/studies", headers={"Authorization": "Basic YWRtaW46YWRtaW4="}))


@case("export_without_the_admin_token", (401, "missing_token"))
def _export_unauthorised(h: Harness, _: None) -> Outcome:
    return http_outcome(h.http().get("/api/v1/admin/studies/hostile/export.zip"))


# -- out-of-order pages --


@case("a_survey_not_reached_yet", (409, "page_not_current"), prepare=at_pre_survey)
def _later_survey(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {"comments": "early"}, page="final-survey")


@case("acknowledging_a_survey_page", (404, "page_not_found"), prepare=at_pre_survey)
def _ack_survey(h: Harness, person: Participant) -> Outcome:
    return http_outcome(
        h.http(person.address).post("/api/v1/participant/pages/pre-survey/ack", json={}, headers=person.headers)
    )


@case("a_page_not_in_the_plan", (404, "page_not_found"), prepare=at_pre_survey)
def _unknown_page(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {}, page="block-9-survey")


@case("declining_after_agreeing", (409, "already_answered"), prepare=at_pre_survey)
def _decline_late(h: Harness, person: Participant) -> Outcome:
    response = h.http(person.address).post("/api/v1/participant/consent", json={"agree": False}, headers=person.headers)
    return http_outcome(response)


def _after_pre_survey(h: Harness) -> Participant:
    return h.at_first_drive()


@case("changing_a_passed_survey", (409, "already_answered"), prepare=_after_pre_survey)
def _change_answers(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {**GOOD_PRE_SURVEY, "speed": 21})


@case("a_later_episodes_socket", (4409, "page_not_current"), prepare=_after_pre_survey)
def _later_socket(h: Harness, person: Participant) -> Outcome:
    with h.socket(person.page("block-1-episode-2")["episode_id"], person.address) as ws:
        ws.send(json.dumps({"type": "auth", "token": person.token}))
        return closed(ws)


@case("a_page_id_outside_the_pattern", (422, "invalid_input"), prepare=at_pre_survey)
def _bad_page_id(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {}, page="PRE_SURVEY")


# -- malformed and invalid bodies --


@case("survey_body_that_is_not_json", (400, "malformed_json"), prepare=at_pre_survey)
def _not_json(h: Harness, person: Participant) -> Outcome:
    return raw_survey(h, person, b'{"answers": {')


@case("survey_body_that_is_a_list", (422, "invalid_input"), prepare=at_pre_survey)
def _list_body(h: Harness, person: Participant) -> Outcome:
    return raw_survey(h, person, b"[1, 2]")


@case("survey_with_an_unknown_field", (422, "invalid_input"), prepare=at_pre_survey)
def _extra_field(h: Harness, person: Participant) -> Outcome:
    body = {"answers": GOOD_PRE_SURVEY, "admin": True}
    return http_outcome(
        h.http(person.address).post("/api/v1/participant/surveys/pre-survey", json=body, headers=person.headers)
    )


@case("survey_answers_as_a_list", (422, "invalid_input"), prepare=at_pre_survey)
def _answers_list(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, [25, 40])


@case("survey_number_out_of_range", (422, "invalid_answers"), prepare=at_pre_survey)
def _out_of_range(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {**GOOD_PRE_SURVEY, "speed": 95})


@case("survey_integer_item_with_a_fraction", (422, "invalid_answers"), prepare=at_pre_survey)
def _fraction(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {**GOOD_PRE_SURVEY, "age": 40.5})


@case("survey_number_as_true", (422, "invalid_input"), prepare=at_pre_survey)
def _bool_number(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {**GOOD_PRE_SURVEY, "speed": True})


@case("survey_number_nan", (422, "invalid_input"), prepare=at_pre_survey)
def _nan_answer(h: Harness, person: Participant) -> Outcome:
    return raw_survey(h, person, b'{"answers": {"speed": NaN, "age": 40, "priority": "lane", "nickname": "k"}}')


@case("survey_number_infinity", (422, "invalid_input"), prepare=at_pre_survey)
def _infinite_answer(h: Harness, person: Participant) -> Outcome:
    return raw_survey(h, person, b'{"answers": {"speed": 1e400, "age": 40, "priority": "lane", "nickname": "k"}}')


@case("survey_text_above_its_length", (422, "invalid_answers"), prepare=at_pre_survey)
def _long_text(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {**GOOD_PRE_SURVEY, "nickname": "x" * 201})


@case("survey_choice_with_a_nul_appended", (422, "invalid_answers"), prepare=at_pre_survey)
def _choice_nul(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {**GOOD_PRE_SURVEY, "priority": "lane\x00; DROP TABLE"})


@case("survey_with_an_unknown_item", (422, "invalid_answers"), prepare=at_pre_survey)
def _unknown_item(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {**GOOD_PRE_SURVEY, "is_admin": 1})


@case("survey_without_a_required_item", (422, "invalid_answers"), prepare=at_pre_survey)
def _missing_item(h: Harness, person: Participant) -> Outcome:
    return survey(h, person, {"speed": 25, "age": 40, "priority": "lane"})


@case("negative_page_time", (422, "invalid_input"), prepare=at_pre_survey)
def _negative_time(h: Harness, person: Participant) -> Outcome:
    body = {"answers": GOOD_PRE_SURVEY, "page_time_ms": -5}
    return http_outcome(
        h.http(person.address).post("/api/v1/participant/surveys/pre-survey", json=body, headers=person.headers)
    )


@case("content_length_that_is_not_a_number", (400, "malformed_http"))
def _bad_length(h: Harness, _: None) -> Outcome:
    head = b"POST /api/v1/studies/hostile/entries HTTP/1.1\r\nHost: x\r\nContent-Length: ten\r\n\r\n"
    return _status_of(raw_http(h.server, head))


@case("a_request_line_that_is_not_http", (400, "malformed_http"))
def _not_http(h: Harness, _: None) -> Outcome:
    return _status_of(raw_http(h.server, b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03\r\n\r\n"))


@case("body_above_the_limit", (413, "payload_too_large"), prepare=at_pre_survey)
def _too_large(h: Harness, person: Participant) -> Outcome:
    return raw_survey(h, person, json.dumps({"answers": {"nickname": "y" * 70_000}}).encode())


@case("streamed_body_above_the_limit", (413, "payload_too_large"), prepare=at_pre_survey)
def _streamed_too_large(h: Harness, person: Participant) -> Outcome:
    headers = {**person.headers, "Content-Type": "application/json"}
    chunks = (b"x" * 8192 for _ in range(10))
    return http_outcome(
        h.http(person.address).post("/api/v1/participant/surveys/pre-survey", content=chunks, headers=headers)
    )


@case("a_batch_of_101_events", (422, "invalid_input"), prepare=at_pre_survey)
def _big_batch(h: Harness, person: Participant) -> Outcome:
    return events(h, person, [event(i) for i in range(101)])


@case("an_event_of_an_unknown_kind", (422, "invalid_input"), prepare=at_pre_survey)
def _unknown_kind(h: Harness, person: Participant) -> Outcome:
    return events(h, person, [{"event_id": "e1", "kind": "explode"}])


@case("an_event_with_21_detail_keys", (422, "invalid_input"), prepare=at_pre_survey)
def _many_details(h: Harness, person: Participant) -> Outcome:
    return events(h, person, [event(1, detail={f"k{i}": i for i in range(21)})])


@case("an_event_naming_a_page_not_in_the_plan", (404, "page_not_found"), prepare=at_pre_survey)
def _event_page(h: Harness, person: Participant) -> Outcome:
    return events(h, person, [event(1, page_id="block-9-survey")])


@case("an_entry_with_a_path_as_prolific_id", (422, "invalid_input"))
def _path_pid(h: Harness, _: None) -> Outcome:
    body = {"prolific_pid": "../../etc/passwd", "study_id": "HOSTILE1"}
    return http_outcome(h.http().post("/api/v1/studies/hostile/entries", json=body))


@case("an_entry_with_both_a_prolific_id_and_a_code", (422, "ambiguous_entry"))
def _ambiguous(h: Harness, _: None) -> Outcome:
    body = {"prolific_pid": "p1", "study_id": "HOSTILE1", "link_code": "abcdefghijkl"}
    return http_outcome(h.http().post("/api/v1/studies/hostile/entries", json=body))


@case("an_entry_with_an_unknown_code", (404, "unknown_link"))
def _unknown_code(h: Harness, _: None) -> Outcome:
    return http_outcome(h.http().post("/api/v1/studies/hostile/entries", json={"link_code": "not-a-real-code-123"}))


@case("an_entry_with_a_malformed_resume_token", (422, "invalid_input"))
def _bad_resume(h: Harness, _: None) -> Outcome:
    body = {"link_code": "abcdefghijkl", "resume_token": "x" * 201}
    return http_outcome(h.http().post("/api/v1/studies/hostile/entries", json=body))


@case("an_entry_into_an_unknown_study", (404, "study_not_found"))
def _unknown_study(h: Harness, _: None) -> Outcome:
    return http_outcome(h.http().post("/api/v1/studies/nope/entries", json={}))


@case("export_of_an_unknown_table", (422, "invalid_input"))
def _unknown_table(h: Harness, _: None) -> Outcome:
    return http_outcome(h.admin().get("/api/v1/admin/studies/hostile/export/participants_secret"))


@case("export_in_an_unknown_format", (422, "invalid_input"))
def _unknown_format(h: Harness, _: None) -> Outcome:
    return http_outcome(h.admin().get("/api/v1/admin/studies/hostile/export/participants", params={"format": "xlsx"}))


@case("links_count_of_true", (422, "invalid_input"))
def _links_true(h: Harness, _: None) -> Outcome:
    return http_outcome(h.admin().post("/api/v1/admin/studies/hostile/links", json={"count": True}))


@case("links_count_of_501", (422, "invalid_input"))
def _links_many(h: Harness, _: None) -> Outcome:
    return http_outcome(h.admin().post("/api/v1/admin/studies/hostile/links", json={"count": 501}))


@case("opening_a_study_with_a_string", (422, "invalid_input"))
def _open_string(h: Harness, _: None) -> Outcome:
    return http_outcome(h.admin().patch("/api/v1/admin/studies/hostile", json={"is_open": "yes"}))


# -- the episode socket --


def _episode_of(h: Harness) -> tuple[Participant, str]:
    person = h.at_first_drive()
    return person, person.page("block-1-episode-1")["episode_id"]


def _refused_socket(first: str | bytes | None) -> Attack:
    def attack(h: Harness, prepared: tuple[Participant, str]) -> Outcome:
        person, episode = prepared
        with h.socket(episode, person.address) as ws:
            if first is not None:
                ws.send(first)
            return closed(ws)

    return attack


for name, first, expected in [
    ("socket_silent_past_the_auth_timeout", None, (4408, "auth_timeout")),
    ("socket_binary_first_message", b"\x00\x01", (4400, "binary_message")),
    ("socket_malformed_first_message", "{not json", (4400, "malformed_message")),
    ("socket_start_before_auth", json.dumps({"type": "start"}), (4401, "missing_token")),
    ("socket_forged_token", json.dumps({"type": "auth", "token": "forged"}), (4401, "unknown_token")),
    ("socket_token_with_a_nul", json.dumps({"type": "auth", "token": "abc\x00def"}), (4422, "invalid_message")),
    (
        "socket_old_protocol_version",
        json.dumps({"type": "auth", "token": "t", "protocol_version": 1}),
        (4422, "invalid_message"),
    ),
]:
    case(name, expected, prepare=_episode_of)(_refused_socket(first))


@case("socket_to_no_episode", (4404, "episode_not_found"), prepare=_episode_of)
def _no_episode(h: Harness, prepared: tuple[Participant, str]) -> Outcome:
    person, _ = prepared
    with h.socket("not-an-episode", person.address) as ws:
        with suppress(ConnectionClosed):  # the server may refuse before it reads the token
            ws.send(json.dumps({"type": "auth", "token": person.token}))
        return closed(ws)


def _after_hello_attack(message: str | bytes) -> Attack:
    def attack(h: Harness, prepared: tuple[Participant, str]) -> Outcome:
        person, episode = prepared
        with h.socket(episode, person.address) as ws:
            after_hello(ws, person.token)
            ws.send(message)
            outcome = closed(ws)
        h.wait_released(episode)
        return outcome

    return attack


def _connected(h: Harness) -> tuple[Participant, str]:
    """A participant whose socket has been open once (so the snapshot sees the claimed episode)."""
    person, episode = _episode_of(h)
    with h.socket(episode, person.address) as ws:
        after_hello(ws, person.token)
    h.wait_released(episode)
    return person, episode


for name, message, expected in [
    ("socket_message_above_the_limit", json.dumps({"type": "event", "x": "y" * 20_000}), (4413, "message_too_large")),
    ("socket_binary_message_mid_drive", b"frame", (4400, "binary_message")),
    ("socket_truncated_json_mid_drive", '{"type": "answer", "query_id": "q0-0"', (4400, "malformed_message")),
    (
        "socket_answer_with_a_side_of_middle",
        json.dumps({"type": "answer", "query_id": "q0-0", "side": "middle", "shown_at_ms": 1, "answered_at_ms": 2}),
        (4422, "invalid_message"),
    ),
    (
        "socket_event_detail_nan",
        '{"type": "event", "event_id": "e1", "kind": "focus", "detail": {"n": NaN}}',
        (4422, "invalid_message"),
    ),
    (
        "socket_event_detail_of_400_digits",
        '{"type": "event", "event_id": "e1", "kind": "focus", "detail": {"n": %s}}'.replace("%s", HUGE),
        (4422, "invalid_message"),
    ),
]:
    case(name, expected, prepare=_connected)(_after_hello_attack(message))


@case("socket_second_auth", (409, "already_authenticated"), prepare=_connected)
def _second_auth(h: Harness, prepared: tuple[Participant, str]) -> Outcome:
    person, episode = prepared
    with h.socket(episode, person.address) as ws:
        after_hello(ws, person.token)
        ws.send(json.dumps({"type": "auth", "token": person.token}))
        outcome = next_error(ws)
    h.wait_released(episode)
    return outcome


def _connected_after_sixty_events(h: Harness) -> tuple[Participant, str]:
    person, episode = _connected(h)
    assert events(h, person, [event(i) for i in range(60)]) == (200, None)
    return person, episode


@case(
    "socket_event_past_the_participants_rate",
    (429, "too_many_events"),
    prepare=_connected_after_sixty_events,
    problem=5,
)
def _socket_event_flood(h: Harness, prepared: tuple[Participant, str]) -> Outcome:
    person, episode = prepared
    with h.socket(episode, person.address) as ws:
        after_hello(ws, person.token)
        ws.send(json.dumps({"type": "event", "event_id": "over", "kind": "blur"}))
        outcome = next_error(ws)
    h.wait_released(episode)
    return outcome


# ---- the test ---------------------------------------------------------------------------------------------


def changes(before: dict[str, list[tuple]], after: dict[str, list[tuple]]) -> dict[str, Any]:
    """The rows that differ, per table (for a readable failure)."""
    return {
        name: {"gone": [r for r in rows if r not in after[name]], "new": [r for r in after[name] if r not in rows]}
        for name, rows in before.items()
        if rows != after[name]
    }


def check_case(server: LiveServer, bad: Case) -> None:
    """Prepare, read the stored data, attack, read it again: the outcome, and the data unchanged (or checked)."""
    harness = Harness(server)
    try:
        prepared = bad.prepare(harness)
        before = harness.snapshot()
        outcome = bad.attack(harness, prepared)
        after = harness.snapshot()
        assert outcome == bad.expected
        code = outcome[0]
        assert code < 500 if code < 1000 else 4400 <= code < 4500, "no input may get a server error"
        if bad.check is None:
            assert after == before, f"a refused request changed stored data: {changes(before, after)}"
        else:
            bad.check(harness, prepared, before, after)
    finally:
        harness.close()


def test_bad_inputs_are_refused_and_change_nothing(server: LiveServer, subtests: pytest.Subtests):
    """Every case of the catalogue, one subtest each, against this database's server (one test per database, so
    that parallel workers each start one server)."""
    for bad in CASES:
        with subtests.test(bad.name):
            check_case(server, bad)


def test_the_catalogue_covers_every_problem_and_forty_more_cases():
    assert {c.problem for c in CASES if c.problem} == {1, 2, 3, 4, 5, 6, 7, 9}  # 8: start-time checks elsewhere
    assert len([c for c in CASES if c.problem is None]) >= 40
    assert len({c.name for c in CASES}) == len(CASES)
