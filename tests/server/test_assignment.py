"""Counterbalancing designs and their balance over real entries, concurrent ones included."""

from __future__ import annotations

import itertools
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from datetime import timedelta
from pathlib import Path

import pytest
from sqlalchemy import select, update

from backend.server.assignment import OrderLoad, condition_orders, pick_order, williams_square
from backend.server.db.base import utcnow
from backend.server.db.engine import Database
from backend.server.db.migrate import upgrade_database
from backend.server.db.models import Participant, ParticipantStatus
from backend.server.protocol import LoadedProtocol
from backend.server.schemas import EntryCreate
from backend.server.services.entry import enter_study
from backend.server.services.studies import ProtocolCache, register_study


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_williams_square_balances_positions_and_carry_over(n: int):
    rows = williams_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    assert all(sorted(row) == list(range(n)) for row in rows)
    repeats = len(rows) // n
    for position in range(n):
        assert Counter(row[position] for row in rows) == dict.fromkeys(range(n), repeats)
    pairs = Counter((row[i], row[i + 1]) for row in rows for i in range(n - 1))
    assert set(pairs) == {(a, b) for a in range(n) for b in range(n) if a != b}
    assert len(set(pairs.values())) == 1


def test_all_orders_are_every_permutation():
    assert condition_orders(3, "all_orders") == list(itertools.permutations(range(3)))


def test_pick_order_prefers_the_least_taken_then_fewest_completed():
    loads = [OrderLoad(0, completed=2), OrderLoad(1, completed=1, active=1), OrderLoad(2, active=1)]
    assert pick_order(loads) == 2
    assert pick_order([OrderLoad(0, completed=1), OrderLoad(1, active=1)]) == 1
    assert pick_order([OrderLoad(0), OrderLoad(1)]) == 0


def _database(url: str, loaded: LoadedProtocol) -> Database:
    database = Database(url)
    upgrade_database(database.engine)
    with database.session(write=True) as session:
        register_study(session, loaded)
    return database


def _enter(database: Database, cache: ProtocolCache, pid: str) -> int:
    with database.session(write=True) as session:
        entry = EntryCreate(prolific_pid=pid, study_id="STUDY1")
        # takeover_s=0: a returning person's earlier browser counts as gone (what the live window decides)
        ctx, _, _ = enter_study(session, cache, "small", entry, utcnow(), takeover_s=0)
        return ctx.participant.order_index


def test_concurrent_entries_fill_every_order_equally(database_url: str, small_protocol: LoadedProtocol):
    database = _database(database_url, small_protocol)
    cache = ProtocolCache()
    try:
        with ThreadPoolExecutor(max_workers=6) as pool:
            orders = list(pool.map(lambda i: _enter(database, cache, f"pid{i}"), range(18)))
            again = list(pool.map(lambda i: _enter(database, cache, f"pid{i}"), range(6)))  # returning people
        assert Counter(orders) == dict.fromkeys(range(6), 3)
        assert again == orders[:6]
        with database.session() as session:
            assert len(session.scalars(select(Participant)).all()) == 18
    finally:
        database.dispose()


def test_dropouts_release_their_slot(tmp_path: Path, small_protocol: LoadedProtocol):
    database = _database(f"sqlite:///{tmp_path / 'a.sqlite3'}", small_protocol)
    cache = ProtocolCache()
    try:
        first = [_enter(database, cache, f"p{i}") for i in range(6)]
        assert sorted(first) == list(range(6))
        idle = utcnow() - timedelta(seconds=small_protocol.protocol.counterbalancing.release_inactive_after_s + 1)
        with database.session(write=True) as session:
            session.execute(update(Participant).where(Participant.order_index == 4).values(last_seen_at=idle))
        assert _enter(database, cache, "newcomer") == 4
        with database.session() as session:
            statuses = Counter(session.scalars(select(Participant.status)))
        assert statuses == {ParticipantStatus.ACTIVE: 6, ParticipantStatus.DROPPED: 1}
        _enter(database, cache, "p4")  # the drop-out comes back and may finish
        with database.session() as session:
            back = session.scalars(select(Participant).where(Participant.external_id == "p4")).one()
        assert back.status == ParticipantStatus.ACTIVE and back.entry_count == 2
    finally:
        database.dispose()


def test_completed_participants_count_towards_balance(tmp_path: Path, small_protocol: LoadedProtocol):
    database = _database(f"sqlite:///{tmp_path / 'b.sqlite3'}", small_protocol)
    cache = ProtocolCache()
    try:
        for i in range(6):
            _enter(database, cache, f"p{i}")
        with database.session(write=True) as session:
            session.execute(
                update(Participant).where(Participant.order_index != 2).values(status=ParticipantStatus.COMPLETED)
            )
            session.execute(
                update(Participant).where(Participant.order_index == 2).values(status=ParticipantStatus.DECLINED)
            )
        assert _enter(database, cache, "next") == 2  # a declined participant frees the slot too
    finally:
        database.dispose()
