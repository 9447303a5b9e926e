"""Shared by the episode-storage tests: a one-episode study and an app whose participant has reached it."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi import FastAPI
from sqlalchemy import select

from backend.server.app import create_app
from backend.server.db.models import Episode
from backend.server.protocol import parse_protocol
from tests.protocols import small_protocol
from tests.server.conftest import make_settings

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient` is deprecated")
    from fastapi.testclient import TestClient

STUDY = small_protocol(
    "lease",
    ["{id: cond_alpha, method: random, p: 0.4}"],
    "{per_condition: 1, duration_s: 4, seeds: [6], countdown_s: 0}",
)
MODEL = "0" * 64


@pytest.fixture
def app(tmp_path: Path, database_url: str) -> Iterator[FastAPI]:
    app = create_app(make_settings(tmp_path, database_url), parse_protocol(STUDY, source="lease.yaml"))
    yield app
    app.state.interject.db.dispose()


@pytest.fixture
def episode_id(app: FastAPI) -> int:
    """The row id of a new participant's (only) episode, its page reached."""
    client = TestClient(app)
    token = client.post("/api/v1/studies/lease/entries", json={}).json()["token"]
    headers = {"Authorization": f"Bearer {token}"}
    client.post("/api/v1/participant/consent", json={"agree": True}, headers=headers).raise_for_status()
    with app.state.interject.db.session() as session:
        return session.scalars(select(Episode.id)).one()
