"""Settings: environment variables, fail-fast on unsafe configurations, the persisted admin token."""

from __future__ import annotations

import stat
from pathlib import Path

import pytest
from pydantic import ValidationError

from backend.server.settings import Settings


def test_environment_variables_configure_the_server(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):
    monkeypatch.setenv("INTERJECT_PORT", "9123")
    monkeypatch.setenv("INTERJECT_DATABASE_URL", "postgres://u@db/x")
    monkeypatch.setenv("INTERJECT_VAR_DIR", str(tmp_path))
    settings = Settings()
    assert settings.port == 9123
    assert settings.resolved_database_url == "postgresql+psycopg://u@db/x"
    assert settings.base_url == "http://127.0.0.1:9123"


def test_default_database_is_sqlite_under_var(tmp_path: Path):
    settings = Settings(var_dir=tmp_path)
    assert settings.resolved_database_url == f"sqlite:///{tmp_path.resolve() / 'interject.sqlite3'}"


@pytest.mark.parametrize(
    ("fields", "fragment"),
    [
        ({"admin_token": "changethis"}, "at least 32"),
        ({"admin_token": "short"}, "at least 32"),
        ({"host": "0.0.0.0"}, "travel in clear"),
        ({"host": "10.1.2.3", "public_url": "http://study.example.org"}, "travel in clear"),
        ({"database_url": "mysql://x"}, "sqlite:///"),
        ({"max_body_bytes": 10}, "greater than or equal"),
    ],
)
def test_unsafe_configurations_fail_fast(fields: dict, fragment: str, tmp_path: Path):
    with pytest.raises(ValidationError, match=fragment):
        Settings(var_dir=tmp_path, **fields)


def test_exposed_host_is_fine_behind_tls_or_when_explicitly_allowed(tmp_path: Path):
    behind_tls = Settings(var_dir=tmp_path, host="0.0.0.0", public_url="https://study.example.org/")
    assert behind_tls.base_url == "https://study.example.org"
    assert Settings(var_dir=tmp_path, host="0.0.0.0", allow_insecure_http=True).host == "0.0.0.0"


def test_generated_admin_token_is_kept_across_restarts(tmp_path: Path):
    settings = Settings(var_dir=tmp_path / "var")
    token, created = settings.ensure_admin_token()
    again, created_again = Settings(var_dir=tmp_path / "var").ensure_admin_token()
    assert created and not created_again
    assert token == again and len(token) >= 32
    assert stat.S_IMODE(settings.admin_token_file.stat().st_mode) == 0o600


def test_configured_admin_token_wins(tmp_path: Path):
    token = "Zq8f3Kp0vW2xY7bN4mR9tL1sH6dJ5gC0aE3uI8oP"
    assert Settings(var_dir=tmp_path, admin_token=token).ensure_admin_token() == (token, False)
    assert not (tmp_path / "admin_token").exists()
