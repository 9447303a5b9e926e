"""Bringing a database to the newest schema with Alembic, programmatically (the server does it at start)."""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Connection, Engine, text

MIGRATIONS_DIR = Path(__file__).resolve().parent / "migrations"
_LOCK_KEY = 7_436_921_001  # PostgreSQL advisory lock: one instance migrates at a time


def alembic_config(connection: Connection | None = None) -> Config:
    """Alembic configuration pointing at the packaged migrations (no alembic.ini needed)."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    if connection is not None:
        config.attributes["connection"] = connection
    return config


def upgrade_database(engine: Engine) -> None:
    """Apply every pending migration in one transaction."""
    with engine.begin() as connection:
        if connection.dialect.name == "postgresql":
            connection.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": _LOCK_KEY})
        command.upgrade(alembic_config(connection), "head")


def current_revision(engine: Engine) -> str | None:
    """The revision the database is at (None for an empty database)."""
    with engine.connect() as connection:
        return MigrationContext.configure(connection).get_current_revision()


def head_revision() -> str | None:
    """The newest revision shipped."""
    return ScriptDirectory.from_config(alembic_config()).get_current_head()


def upgrade_url(url: str) -> tuple[str | None, str | None]:
    """Migrate the database at ``url`` to the newest schema; returns (revision before, revision after).

    What ``interject db upgrade`` runs (a deployment's one-shot migration step before the app starts). Safe
    to run while instances start: on PostgreSQL an advisory lock lets one migrate at a time, and the others
    then find nothing to do.
    """
    from backend.server.db.engine import make_engine

    engine = make_engine(url)
    try:
        before = current_revision(engine)
        upgrade_database(engine)
        return before, current_revision(engine)
    finally:
        engine.dispose()
