"""Issue 15's checks that are not a request to a live server: what the server refuses at start (weak admin
tokens, files others may read), how the generated token is shown, the Prolific study id, the event quota,
the export and response-time rules as functions, and the API docs switch. The live catalogue is
test_bad_inputs.py."""

from __future__ import annotations

import io
import os
import stat
from datetime import timedelta
from pathlib import Path

import pytest
import uvicorn
from fastapi.testclient import TestClient
from pydantic import ValidationError

from backend.server import commands
from backend.server.app import create_app
from backend.server.db.base import utcnow
from backend.server.episodes.store import bounded_response_time_ms
from backend.server.export import FORMULA_TRIGGERS, neutralise_formula
from backend.server.protocol import load_protocol, parse_protocol
from backend.server.serving import redact_query
from backend.server.settings import Settings, token_weakness
from backend.server.text import clean_text
from tests.server.conftest import PROTOCOLS, SMALL_STUDY, admin_headers, bearer, make_settings

ENTER = "/api/v1/studies/small/entries"


# ---- problem 8: secrets hygiene ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "token",
    [
        "a" * 32,
        "ab" * 20,
        "abcdefghijklmnopqrstuvwxyz012345",
        "passwordpasswordpasswordpassword",
        "test-admin-token-" + "x" * 32,
        "0123456789" * 4,
    ],
)
def test_weak_admin_tokens_are_refused(token: str, tmp_path: Path):
    assert token_weakness(token) is not None
    with pytest.raises(ValidationError, match="guessable"):
        Settings(var_dir=tmp_path, admin_token=token)


def test_random_admin_tokens_are_accepted(tmp_path: Path):
    for token in ["Zq8f3Kp0vW2xY7bN4mR9tL1sH6dJ5gC0aE3uI8oP", "4f1c9a2e7b3d8c6f0a5e9b2d7c4f1a8e"]:
        assert Settings(var_dir=tmp_path, admin_token=token).ensure_admin_token() == (token, False)


def test_a_kept_admin_token_that_others_may_read_is_refused(tmp_path: Path):
    settings = Settings(var_dir=tmp_path)
    token, created = settings.ensure_admin_token()
    assert created and stat.S_IMODE(settings.admin_token_file.stat().st_mode) == 0o600
    settings.admin_token_file.chmod(0o644)
    with pytest.raises(ValueError, match="chmod 600"):
        settings.ensure_admin_token()
    settings.admin_token_file.chmod(0o600)
    assert settings.ensure_admin_token() == (token, False)


def test_a_kept_weak_admin_token_is_refused(tmp_path: Path):
    settings = Settings(var_dir=tmp_path)
    settings.admin_token_file.parent.mkdir(parents=True, exist_ok=True)
    descriptor = os.open(settings.admin_token_file, os.O_WRONLY | os.O_CREAT, 0o600)
    with os.fdopen(descriptor, "w") as handle:
        handle.write("a" * 40 + "\n")
    with pytest.raises(ValueError, match="guessable"):
        settings.ensure_admin_token()


def test_sqlite_files_are_private_and_loose_ones_refused(tmp_path: Path):
    protocol = parse_protocol(SMALL_STUDY, source="small.yaml")
    app = create_app(make_settings(tmp_path), protocol)
    app.state.interject.db.dispose()
    database = tmp_path / "study.sqlite3"
    assert stat.S_IMODE(database.stat().st_mode) == 0o600
    database.chmod(0o644)
    with pytest.raises(ValueError, match="chmod 600"):
        create_app(make_settings(tmp_path), protocol)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_generated_admin_token_is_shown_only_on_a_terminal(tmp_path: Path):
    path = tmp_path / "admin_token"
    log = io.StringIO()
    commands.announce_admin_token("generated-secret", True, path, False, log)
    assert "generated-secret" not in log.getvalue() and str(path) in log.getvalue()
    terminal = _Terminal()
    commands.announce_admin_token("generated-secret", True, path, False, terminal)
    assert "generated-secret" in terminal.getvalue()


def test_serve_keeps_a_generated_token_out_of_its_output(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
):
    protocol = tmp_path / "small.yaml"
    protocol.write_text(SMALL_STUDY, encoding="utf-8")
    model_dir = make_settings(tmp_path).model_dir
    monkeypatch.setenv("INTERJECT_VAR_DIR", str(tmp_path / "served"))
    monkeypatch.setenv("INTERJECT_MODEL_DIR", str(model_dir))
    monkeypatch.setattr(uvicorn, "run", lambda *args, **kwargs: None)
    commands.serve(protocol, f"sqlite:///{tmp_path / 'served.sqlite3'}", None, None)
    token = (tmp_path / "served" / "admin_token").read_text().strip()
    output = capsys.readouterr()
    assert "admin token: generated now into" in output.out
    assert token not in output.out + output.err


# ---- problem 4: the Prolific study id ----------------------------------------------------------------------


def test_prolific_entries_need_the_protocols_study_id(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    unset = SMALL_STUDY.replace(", prolific_study_id: STUDY1", "")
    app = create_app(make_settings(tmp_path), parse_protocol(unset, source="small.yaml"))
    response = TestClient(app).post(ENTER, json={"prolific_pid": "p1", "study_id": "ANYTHING"})
    assert response.status_code == 422 and response.json()["error"] == "prolific_study_not_set"
    file = tmp_path / "unset.yaml"
    file.write_text(unset, encoding="utf-8")
    assert commands.validate_protocol_file(file) == 0
    assert "prolific_study_id is not set" in capsys.readouterr().err


def test_the_shipped_demo_names_its_prolific_study_and_the_paper_protocol_still_loads():
    demo = load_protocol(PROTOCOLS / "demo.yaml").protocol
    assert demo.entry.prolific_study_id == "interject-demo" and not commands.protocol_warnings(demo)
    paper = load_protocol(PROTOCOLS / "paper_driving_study.yaml").protocol  # pinned text: the lead adds the line
    assert paper.entry.prolific


# ---- problem 5: the per-participant event quota ------------------------------------------------------------


def test_events_past_the_participants_quota_are_refused(tmp_path: Path):
    app = create_app(make_settings(tmp_path, max_events_per_participant=100), parse_protocol(SMALL_STUDY))
    client = TestClient(app)
    token = client.post(ENTER, json={"prolific_pid": "p1", "study_id": "STUDY1"}).json()["token"]
    batch = [{"event_id": f"e{i}", "kind": "focus"} for i in range(100)]
    assert client.post("/api/v1/participant/events", json={"events": batch}, headers=bearer(token)).status_code == 200
    over = client.post(
        "/api/v1/participant/events", json={"events": [{"event_id": "one-more", "kind": "blur"}]}, headers=bearer(token)
    )
    assert over.status_code == 429 and over.json()["error"] == "event_quota_reached"
    resent = client.post("/api/v1/participant/events", json={"events": batch[:3]}, headers=bearer(token))
    assert resent.json() == {"stored": 0, "duplicates": 3}


# ---- the rules as functions ---------------------------------------------------------------------------------


def test_formula_cells_are_neutralised_and_others_kept():
    for trigger in FORMULA_TRIGGERS:
        assert neutralise_formula(trigger + "1+1") == "'" + trigger + "1+1"
    for text in ["plain", "1+1", " =1", "'=1", "", None]:
        assert neutralise_formula(text) == text


def test_text_is_normalised_to_what_both_databases_store():
    assert clean_text("a\x00b\x1b\x7f\x85c\td\ne\rf") == "abc\td\ne\rf"
    assert clean_text("cafe\u0301") == "café"
    with pytest.raises(ValueError, match="surrogate"):
        clean_text("a\ud800")


def test_response_times_are_bounded_by_the_servers_clock():
    shown = utcnow()
    assert bounded_response_time_ms(400.0, shown, shown) == 0.0
    later = shown + timedelta(seconds=2)
    assert bounded_response_time_ms(400.0, shown, later) == 400.0
    assert bounded_response_time_ms(1e14, shown, later) == 2000.0
    assert bounded_response_time_ms(-5.0, shown, later) == 2000.0


def test_access_logs_lose_codes_and_prolific_ids():
    line = '127.0.0.1:5 - "GET /s/demo?code=Zx9-abc&PROLIFIC_PID=5f0&lang=de HTTP/1.1" 200'
    assert (
        redact_query(line) == '127.0.0.1:5 - "GET /s/demo?code=[redacted]&PROLIFIC_PID=[redacted]&lang=de HTTP/1.1" 200'
    )


# ---- problem 6: API docs ------------------------------------------------------------------------------------


def test_api_docs_are_off_by_default_and_only_for_loopback(tmp_path: Path):
    protocol = parse_protocol(SMALL_STUDY)
    client = TestClient(create_app(make_settings(tmp_path), protocol))
    assert client.get("/docs").status_code == 404
    assert client.get("/openapi.json").status_code == 200
    docs = TestClient(create_app(make_settings(tmp_path / "docs", api_docs=True), protocol)).get("/docs")
    assert docs.status_code == 200 and "frame-ancestors 'none'" in docs.headers["Content-Security-Policy"]
    with pytest.raises(ValidationError, match="loopback"):
        Settings(var_dir=tmp_path, host="0.0.0.0", allow_insecure_http=True, api_docs=True)


def test_hsts_only_when_served_over_https(tmp_path: Path):
    protocol = parse_protocol(SMALL_STUDY)
    plain = TestClient(create_app(make_settings(tmp_path), protocol)).get("/api/v1/health")
    assert "Strict-Transport-Security" not in plain.headers
    behind_tls = make_settings(tmp_path / "tls", public_url="https://study.example.org")
    secure = TestClient(create_app(behind_tls, protocol)).get("/api/v1/health", headers=admin_headers())
    assert secure.headers["Strict-Transport-Security"].startswith("max-age=")


def test_rate_limits_must_parse(tmp_path: Path):
    with pytest.raises(ValidationError, match="rate limit"):
        Settings(var_dir=tmp_path, rate_limit_entries="lots")
