"""Property-based testing of the whole HTTP API against its own OpenAPI schema (schemathesis).

Requests are generated from the schema, valid and invalid alike, with real participant and admin
tokens so that generation reaches past authentication. Every default check must hold: no server
error (5xx), responses match the schema and their declared status codes, invalid input is refused.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings

from backend.server.app import create_app
from backend.server.protocol import parse_protocol
from tests.server.conftest import ADMIN_TOKEN, SMALL_STUDY, TestClient, make_settings

pytestmark = pytest.mark.slow

# schemathesis' pytest loader needs the schema at import time, so the app is built here (in a temp dir).
_WORKDIR = Path(tempfile.mkdtemp(prefix="interject-schemathesis-"))
APP = create_app(make_settings(_WORKDIR), parse_protocol(SMALL_STUDY + "screening: {}\n"))  # every route reachable
PARTICIPANT_TOKEN = (
    TestClient(APP)
    .post("/api/v1/studies/small/entries", json={"prolific_pid": "fuzz", "study_id": "STUDY1"})
    .json()["token"]
)
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


def teardown_module() -> None:
    APP.state.interject.db.dispose()
    shutil.rmtree(_WORKDIR, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=20, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
def test_api_holds_its_schema(case: schemathesis.Case) -> None:
    token = ADMIN_TOKEN if case.path.startswith("/api/v1/admin") else PARTICIPANT_TOKEN
    case.call_and_validate(headers={"Authorization": f"Bearer {token}"})
