"""Browser tests: a real ``interject serve`` on a loopback port with a temporary SQLite database, driven by
Playwright in the system's Chromium (``/usr/bin/chromium``; Playwright's own browser download is not used).

They need the frontend build (``frontend/dist``, made by ``make frontend``) and build nothing themselves.
Select them with ``-m e2e``; screenshots go to ``var/screenshots/``.
"""

from __future__ import annotations

import os
import secrets
import shutil
import socket
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from backend.server.db.engine import Database
from backend.server.readiness import NotReadyError, wait_until_healthy
from backend.server.settings import PROJECT_ROOT
from tests.devmodel import export_development_network

ADMIN_TOKEN = secrets.token_urlsafe(32)  # random per run, like a real one (a weak token is refused)
CHROMIUM = os.environ.get("INTERJECT_E2E_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-gpu",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
FRONTEND_INDEX = PROJECT_ROOT / "frontend" / "dist" / "index.html"
SCREENSHOTS = PROJECT_ROOT / "var" / "screenshots"
VIEWPORT = {"width": 1280, "height": 720}


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "e2e: browser tests against a live server (need frontend/dist and Chromium)")


@dataclass
class LiveServer:
    url: str
    database: Database
    log: Path


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _model_env(folder: Path) -> dict[str, str]:
    """Episodes need a driving Q-library: the seeded development network of the server tests, one worker."""
    return {"INTERJECT_MODEL_DIR": str(export_development_network(folder / "model")), "INTERJECT_EPISODE_WORKERS": "1"}


@contextmanager
def serve(tmp_path: Path, protocol: Path) -> Iterator[LiveServer]:
    """``interject serve`` with ``protocol`` on a free loopback port, a fresh SQLite database and the
    development network; stopped afterwards."""
    if not FRONTEND_INDEX.is_file():
        pytest.fail("frontend/dist is missing: build it with `make frontend` (make test does)")
    database_url = f"sqlite:///{tmp_path / 'e2e.sqlite3'}"
    port = _free_port()
    log = tmp_path / "server.log"
    env = {
        **os.environ,
        "INTERJECT_VAR_DIR": str(tmp_path / "var"),
        "INTERJECT_ADMIN_TOKEN": ADMIN_TOKEN,
        **_model_env(tmp_path),
    }
    command = [sys.executable, "-m", "backend.cli", "serve", "--protocol", str(protocol), "--db", database_url]
    with log.open("wb") as output:
        process = subprocess.Popen(
            [*command, "--port", str(port)], cwd=PROJECT_ROOT, env=env, stdout=output, stderr=subprocess.STDOUT
        )
    url = f"http://127.0.0.1:{port}"
    try:
        try:
            wait_until_healthy(url, process, timeout_s=90)
        except NotReadyError as exc:
            pytest.fail(f"{exc}:\n{log.read_text()}")
        database = Database(database_url)
        yield LiveServer(url, database, log)
        database.dispose()
    finally:
        process.terminate()
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@pytest.fixture(scope="module")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """The demo protocol's server."""
    with serve(tmp_path_factory.mktemp("e2e-server"), PROJECT_ROOT / "study_protocols" / "demo.yaml") as server:
        yield server


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if shutil.which(CHROMIUM) is None:
        pytest.fail(f"no Chromium at {CHROMIUM}: install it (`apt-get install chromium`; .ci/run does)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        instance = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield instance
        instance.close()


@pytest.fixture
def screenshots() -> Path:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    return SCREENSHOTS
