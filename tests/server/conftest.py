"""Fixtures of the study server tests: protocols, databases (SQLite files, throw-away PostgreSQL), apps, clients."""

from __future__ import annotations

import secrets
import textwrap
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import psycopg
import pytest
from fastapi import FastAPI

with warnings.catch_warnings():
    # starlette's TestClient wants httpx2 (not released for this lock); the warning is about its transport.
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient` is deprecated")
    from fastapi.testclient import TestClient

from backend.server.app import create_app
from backend.server.protocol import LoadedProtocol, load_protocol, parse_protocol
from backend.server.settings import PROJECT_ROOT, Settings

PROTOCOLS = PROJECT_ROOT / "study_protocols"
ADMIN_TOKEN = secrets.token_urlsafe(32)
"""Random per test process, like a real one (a repeated or worded token would be refused as weak)."""
PG_ADMIN = "host=127.0.0.1 port=5432 user=postgres dbname=postgres connect_timeout=3"
METHOD_WORDS = ("evoi", "uncertainty", "random")

SMALL_STUDY = textwrap.dedent(
    """\
    slug: small
    title: Small study
    conditions:
      - {id: ours, method: evoi, c: 0.05}
      - {id: uncertainty, method: uncertainty, threshold: 46}
      - {id: random, method: random, p: 0.2}
    episodes: {per_condition: 2, duration_s: 10, seeds: [7, 8], countdown_s: 1}
    counterbalancing: {scheme: all_orders, release_inactive_after_s: 600}
    entry: {prolific: true, links: true, anonymous: false, prolific_study_id: STUDY1}
    consent: {text: Please agree.}
    instructions:
      - {title: How it works, text: Ride along and answer.}
    pre_survey:
      title: About you
      items:
        - {id: preferred_speed_m_s, kind: number, text: "Speed?", min: 20, max: 30}
        - id: priority
          kind: choice
          text: Lane or speed?
          options: [{value: lane, label: Lane}, {value: speed, label: Speed}]
    block_survey:
      title: About this car
      items:
        - {id: drove_well, kind: likert, text: It drove well.}
        - {id: adapted_well, kind: likert, text: It adapted.}
    final_survey:
      title: End
      items:
        - {id: comments, kind: text, text: "Comments?", required: false, max_length: 50}
    attention_check: {text: "Pick 'Somewhat agree'.", expected: 5, after_block: 2}
    practice:
      seed: 99
      duration_s: 5
      condition: {id: practice, method: random, p: 0.5}
    completion: {code: DONE-123, redirect_url: "https://example.org/done?cc=DONE-123"}
    """
)


@pytest.fixture(scope="session")
def dev_model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A development Q-library artifact (seeded random weights, tests only) for servers that run episodes."""
    from tests.devmodel import export_development_network

    return export_development_network(tmp_path_factory.mktemp("dev-model"))


@pytest.fixture
def small_protocol() -> LoadedProtocol:
    return parse_protocol(SMALL_STUDY, source="small.yaml")


@pytest.fixture
def paper_protocol() -> LoadedProtocol:
    return load_protocol(PROTOCOLS / "paper_driving_study.yaml")


def _postgres_available() -> bool:
    try:
        with psycopg.connect(PG_ADMIN):
            return True
    except psycopg.Error:
        return False


@contextmanager
def throwaway_postgres() -> Iterator[str]:
    """A fresh PostgreSQL database on the local server (its URL), dropped afterwards.

    The local server is part of the test environment (.ci/run starts it): its absence is a failure, not a skip.
    """
    if not _postgres_available():
        pytest.fail("no PostgreSQL server on 127.0.0.1:5432 (start it: see .ci/run)")
    name = f"interject_test_{secrets.token_hex(6)}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as connection:
        connection.execute(f"CREATE DATABASE {name}")
    try:
        yield f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    finally:
        with psycopg.connect(PG_ADMIN, autocommit=True) as connection:
            connection.execute(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")


@pytest.fixture
def postgres_url() -> Iterator[str]:
    """A fresh PostgreSQL database for one test."""
    with throwaway_postgres() as url:
        yield url


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """Each test using it runs on a SQLite file and on a throw-away PostgreSQL database."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'study.sqlite3'}"
    return request.getfixturevalue("postgres_url")


def make_settings(tmp_path: Path, database_url: str | None = None, **extra: object) -> Settings:
    """Settings of a test app; its episodes (if its lifespan runs) use the development Q-library, one worker."""
    from tests.devmodel import export_development_network

    model_dir = tmp_path / "dev-model"
    if not model_dir.exists():
        export_development_network(model_dir)
    return Settings(
        var_dir=tmp_path / "var",
        database_url=database_url or f"sqlite:///{tmp_path / 'study.sqlite3'}",
        admin_token=ADMIN_TOKEN,
        touch_interval_s=0,
        model_dir=model_dir,
        episode_workers=1,
        **extra,
    )


@pytest.fixture
def small_app(tmp_path: Path, small_protocol: LoadedProtocol) -> Iterator[FastAPI]:
    app = create_app(make_settings(tmp_path), small_protocol)
    yield app
    app.state.interject.db.dispose()


@pytest.fixture
def client(small_app: FastAPI) -> TestClient:
    return TestClient(small_app)


def admin_headers() -> dict[str, str]:
    return {"Authorization": f"Bearer {ADMIN_TOKEN}"}


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}
