"""Migrations match the models on both backends; SQLite runs in WAL mode with foreign keys enforced."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import text
from sqlalchemy.exc import IntegrityError

from backend.server.db.engine import Database
from backend.server.db.migrate import current_revision, head_revision, upgrade_database
from backend.server.db.models import Base


def test_migrations_create_exactly_the_models(database_url: str):
    database = Database(database_url)
    try:
        assert current_revision(database.engine) is None
        upgrade_database(database.engine)
        upgrade_database(database.engine)  # idempotent: a restart runs it again
        assert current_revision(database.engine) == head_revision()
        with database.engine.connect() as connection:
            context = MigrationContext.configure(connection, opts={"compare_type": True})
            assert compare_metadata(context, Base.metadata) == []
    finally:
        database.dispose()


def test_sqlite_is_wal_with_foreign_keys(tmp_path: Path):
    database = Database(f"sqlite:///{tmp_path / 'nested' / 'x.sqlite3'}")
    try:
        upgrade_database(database.engine)
        with database.engine.connect() as connection:
            assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
        with pytest.raises(IntegrityError), database.session(write=True) as session:
            session.execute(
                text(
                    "INSERT INTO condition_assignments (participant_id, block_index, block_label, condition_id, method,"
                    " parameters, beta, repeat_rule) VALUES (999, 0, 'Car A', 'x', 'evoi', '{}', 10, 'exclude')"
                )
            )
    finally:
        database.dispose()
