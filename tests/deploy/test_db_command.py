"""``interject db upgrade`` and ``interject db current``: the one-shot migration step of a deployment."""

from __future__ import annotations

from typer.testing import CliRunner

from backend.cli import app
from backend.server.db.migrate import head_revision


def test_upgrade_migrates_once_and_current_reports_it(database_url: str):
    runner = CliRunner()
    behind = runner.invoke(app, ["db", "current", "--db", database_url])
    assert behind.exit_code == 1 and "(empty)" in behind.output
    first = runner.invoke(app, ["db", "upgrade", "--db", database_url])
    assert first.exit_code == 0 and f"to {head_revision()}" in first.output
    again = runner.invoke(app, ["db", "upgrade", "--db", database_url])
    assert again.exit_code == 0 and "up to date" in again.output
    current = runner.invoke(app, ["db", "current", "--db", database_url])
    assert current.exit_code == 0 and f"revision {head_revision()}" in current.output
