"""Migrations match the models on both backends, and the newest one applies to (and comes off) a database
with data; SQLite runs in WAL mode with foreign keys enforced."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, text
from sqlalchemy.exc import IntegrityError

from backend.server.db.base import utcnow
from backend.server.db.engine import Database
from backend.server.db.migrate import alembic_config, current_revision, head_revision, upgrade_database
from backend.server.db.models import Base


def _insert_a_study(connection) -> None:
    """A row that a migration must keep."""
    connection.execute(
        text(
            "INSERT INTO studies (slug, title, protocol_text, protocol_sha256, is_open, created_at)"
            " VALUES ('s', 'S', 'slug: s', :sha, true, :now)"
        ),
        {"sha": "0" * 64, "now": utcnow()},
    )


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


def test_0005_adds_step_features_to_a_database_with_data_and_comes_off_again(database_url: str):
    database = Database(database_url)
    try:
        with database.engine.begin() as connection:
            command.upgrade(alembic_config(connection), "0004")
        with database.engine.begin() as connection:
            _insert_a_study(connection)
        upgrade_database(database.engine)
        assert current_revision(database.engine) == head_revision()
        columns = {column["name"]: column for column in inspect(database.engine).get_columns("step_features")}
        assert list(columns) == [
            "episode_id",
            "step_index",
            "collision",
            "lane",
            "forward_speed_m_s",
            "gap_m",
            "lane_change",
            "acceleration_change",
            "on_road",
        ]
        assert [name for name, column in columns.items() if column["nullable"]] == ["gap_m"]
        if database.engine.dialect.name == "postgresql":  # SQLite keeps no column comments
            assert all(column["comment"] for column in columns.values())
        with database.engine.connect() as connection:
            assert connection.execute(text("SELECT slug FROM studies")).scalar_one() == "s"
        with database.engine.begin() as connection:
            command.downgrade(alembic_config(connection), "0004")
        assert "step_features" not in inspect(database.engine).get_table_names()
        upgrade_database(database.engine)
        assert "step_features" in inspect(database.engine).get_table_names()
    finally:
        database.dispose()


def test_0006_adds_the_episodes_task_prior_and_comes_off_again(database_url: str):
    database = Database(database_url)
    try:
        with database.engine.begin() as connection:
            command.upgrade(alembic_config(connection), "0005")
            _insert_a_study(connection)
        upgrade_database(database.engine)
        columns = {column["name"]: column for column in inspect(database.engine).get_columns("episodes")}
        assert columns["task_prior"]["nullable"]  # episodes from before it ran with the v1 network
        if database.engine.dialect.name == "postgresql":
            assert columns["task_prior"]["comment"]
        with database.engine.begin() as connection:
            command.downgrade(alembic_config(connection), "0005")
        assert "task_prior" not in {column["name"] for column in inspect(database.engine).get_columns("episodes")}
        with database.engine.connect() as connection:
            assert connection.execute(text("SELECT slug FROM studies")).scalar_one() == "s"
        upgrade_database(database.engine)
    finally:
        database.dispose()


def test_0007_backfills_the_fixed_order_of_earlier_episodes_and_comes_off_again(database_url: str):
    """Episodes stored before the scenario order existed were driven in the listed order: their scenario is their
    position, and their participants' scenario key is 0."""
    database = Database(database_url)
    try:
        with database.engine.begin() as connection:
            command.upgrade(alembic_config(connection), "0006")
            _insert_a_study(connection)
            connection.execute(
                text(
                    "INSERT INTO participants (public_id, study_id, entry_kind, external_id, token_sha256, status,"
                    " order_index, page_index, entry_count, entered_at, last_seen_at)"
                    " SELECT 'p1', id, 'anonymous', 'x', :sha, 'completed', 3, 9, 1, :now, :now FROM studies"
                ),
                {"sha": "1" * 64, "now": utcnow()},
            )
            for page, practice, block, position, seed in [
                ("practice", True, None, 0, 99),
                ("block-1-episode-1", False, 0, 0, 11),
                ("block-1-episode-2", False, 0, 1, 12),
                ("block-1-episode-3", False, 0, 2, 13),
            ]:
                connection.execute(
                    text(
                        "INSERT INTO episodes (public_id, participant_id, page_id, is_practice, block_index,"
                        " episode_index, condition_id, method, parameters, beta, repeat_rule, seed, duration_s,"
                        " status, attempts) SELECT :public_id, id, :page, :practice, :block, :position, 'ours',"
                        " 'evoi', '{}', 10, 'exclude', :seed, 40, 'completed', 1 FROM participants"
                    ),
                    {
                        "public_id": f"e-{page}",
                        "page": page,
                        "practice": practice,
                        "block": block,
                        "position": position,
                        "seed": seed,
                    },
                )
            connection.execute(  # rows that refer to the episodes: the migration must not recreate their table
                text(
                    "INSERT INTO ego_frames (episode_id, frame_index, t_s, x_m, y_m, vx_m_s, vy_m_s, heading_rad,"
                    " speed_m_s, lane_index, crashed, on_road) SELECT id, 0, 0, 0, 0, 25, 0, 0, 25, 1, false, true"
                    " FROM episodes"
                )
            )
        upgrade_database(database.engine)
        assert current_revision(database.engine) == head_revision()
        columns = {column["name"]: column for column in inspect(database.engine).get_columns("episodes")}
        people = {column["name"]: column for column in inspect(database.engine).get_columns("participants")}
        assert not columns["scenario_index"]["nullable"] and not people["scenario_order_index"]["nullable"]
        if database.engine.dialect.name == "postgresql":
            assert "revision 0007" in columns["scenario_index"]["comment"]
            assert "latin_square" in people["scenario_order_index"]["comment"]
        with database.engine.connect() as connection:
            rows = connection.execute(
                text("SELECT page_id, episode_index, scenario_index, seed FROM episodes ORDER BY page_id")
            ).all()
            keys = connection.execute(text("SELECT order_index, scenario_order_index FROM participants")).all()
        assert [tuple(row) for row in rows] == [
            ("block-1-episode-1", 0, 0, 11),
            ("block-1-episode-2", 1, 1, 12),
            ("block-1-episode-3", 2, 2, 13),
            ("practice", 0, 0, 99),
        ]
        assert [tuple(row) for row in keys] == [(3, 0)]
        with database.engine.begin() as connection:
            command.downgrade(alembic_config(connection), "0006")
        assert "scenario_index" not in {column["name"] for column in inspect(database.engine).get_columns("episodes")}
        people = {column["name"] for column in inspect(database.engine).get_columns("participants")}
        assert "scenario_order_index" not in people
        with database.engine.connect() as connection:
            assert connection.execute(text("SELECT count(*) FROM episodes")).scalar_one() == 4
            assert connection.execute(text("SELECT count(*) FROM ego_frames")).scalar_one() == 4
        upgrade_database(database.engine)
    finally:
        database.dispose()


def test_0009_marks_every_earlier_participant_as_no_pilot_and_comes_off_again(database_url: str):
    database = Database(database_url)
    try:
        with database.engine.begin() as connection:
            command.upgrade(alembic_config(connection), "0008")
        with database.engine.begin() as connection:
            _insert_a_study(connection)
            connection.execute(
                text(
                    "INSERT INTO participants (public_id, study_id, entry_kind, external_id, token_sha256, status,"
                    " order_index, page_index, entry_count, entered_at, last_seen_at)"
                    " SELECT 'p1', id, 'anonymous', 'x', :sha, 'completed', 2, 9, 1, :now, :now FROM studies"
                ),
                {"sha": "1" * 64, "now": utcnow()},
            )
            connection.execute(
                text(
                    "INSERT INTO condition_assignments (participant_id, block_index, block_label, condition_id,"
                    " method, parameters, beta, repeat_rule) SELECT id, 0, 'Car A', 'ours', 'evoi', '{}', 10,"
                    " 'exclude' FROM participants"
                )
            )
        upgrade_database(database.engine)
        with database.engine.connect() as connection:
            assert connection.execute(text("SELECT public_id, is_pilot FROM participants")).all() == [("p1", False)]
        with database.engine.begin() as connection:
            command.downgrade(alembic_config(connection), "0008")
        assert "is_pilot" not in {column["name"] for column in inspect(database.engine).get_columns("participants")}
        with database.engine.connect() as connection:
            assert connection.execute(text("SELECT count(*) FROM condition_assignments")).scalar_one() == 1
    finally:
        database.dispose()


def test_0010_adds_empty_screening_figures_and_comes_off_with_screened_out_as_declined(database_url: str):
    database = Database(database_url)
    try:
        with database.engine.begin() as connection:
            command.upgrade(alembic_config(connection), "0009")
        with database.engine.begin() as connection:
            _insert_a_study(connection)
            connection.execute(
                text(
                    "INSERT INTO participants (public_id, study_id, entry_kind, external_id, token_sha256, status,"
                    " order_index, page_index, entry_count, entered_at, last_seen_at)"
                    " SELECT 'p1', id, 'anonymous', 'x', :sha, 'completed', 2, 9, 1, :now, :now FROM studies"
                ),
                {"sha": "1" * 64, "now": utcnow()},
            )
        upgrade_database(database.engine)
        with database.engine.begin() as connection:
            row = connection.execute(
                text("SELECT status, screening_round_trip_ms, screening_failed, screened_at FROM participants")
            ).one()
            assert tuple(row) == ("completed", None, None, None)
            connection.execute(
                text(
                    "UPDATE participants SET status = 'screened_out', screening_round_trip_ms = 450,"
                    " screening_failed = 'round_trip'"
                )
            )
        with database.engine.begin() as connection:
            command.downgrade(alembic_config(connection), "0009")
        columns = {column["name"] for column in inspect(database.engine).get_columns("participants")}
        assert not {name for name in columns if name.startswith("screen")}
        with database.engine.connect() as connection:
            assert connection.execute(text("SELECT public_id, status FROM participants")).all() == [("p1", "declined")]
        upgrade_database(database.engine)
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
