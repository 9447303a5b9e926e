"""Counterbalancing designs and their balance over real entries, concurrent ones included: the condition orders
and the scenario orders of the blocks (every block drives the seeds its participant's order gives)."""

from __future__ import annotations

import itertools
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from datetime import timedelta
from pathlib import Path

from sqlalchemy import select, update

from backend.envs.scenarios import ordered_seeds, scenario_order, shuffle_generator, williams_square
from backend.server.assignment import OrderLoad, condition_orders, pick_order
from backend.server.db.base import utcnow
from backend.server.db.engine import Database
from backend.server.db.migrate import upgrade_database
from backend.server.db.models import Episode, Participant, ParticipantStatus
from backend.server.protocol import LoadedProtocol, parse_protocol
from backend.server.schemas import EntryCreate
from backend.server.services.entry import enter_study
from backend.server.services.studies import ProtocolCache, register_study
from tests.protocols import small_protocol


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


# ---- scenario orders ---------------------------------------------------------------------------------------

SEEDS = [11, 12, 13]


def _order_study(order: str, extra: str = "") -> LoadedProtocol:
    """Two conditions (two condition orders), three seeds per block driven in ``order``, anonymous entry."""
    return parse_protocol(
        small_protocol(
            "order",
            ["{id: ours, method: evoi, c: 0.05}", "{id: rand, method: random, p: 0.2}"],
            f"{{per_condition: 3, duration_s: 5, seeds: {SEEDS}, order: {order}{extra}}}",
            "counterbalancing: {scheme: all_orders, release_inactive_after_s: 600}\n",
        )
    )


def _enter_anonymous(database: Database, cache: ProtocolCache) -> int:
    with database.session(write=True) as session:
        ctx, _, _ = enter_study(session, cache, "order", EntryCreate(), utcnow(), takeover_s=0)
        return ctx.participant.id


def _blocks(database: Database) -> dict[int, tuple[int, dict[int, list[tuple[int, int]]]]]:
    """Per participant row id: (scenario key, {condition index: [(scenario_index, seed)] by position})."""
    conditions = {"ours": 0, "rand": 1}
    out: dict[int, tuple[int, dict[int, list[tuple[int, int]]]]] = {}
    with database.session() as session:
        for participant in session.scalars(select(Participant)):
            episodes = session.scalars(
                select(Episode)
                .where(Episode.participant_id == participant.id, Episode.is_practice.is_(False))
                .order_by(Episode.block_index, Episode.episode_index)
            ).all()
            blocks: dict[int, list[tuple[int, int]]] = {}
            for episode in episodes:
                blocks.setdefault(conditions[episode.condition_id], []).append((episode.scenario_index, episode.seed))
            out[participant.id] = (participant.scenario_order_index, blocks)
    return out


def test_latin_square_rows_fill_evenly_and_every_block_drives_its_row(database_url: str):
    database = _database(database_url, _order_study("latin_square"))
    cache = ProtocolCache()
    try:
        with ThreadPoolExecutor(max_workers=4) as pool:
            list(pool.map(lambda _: _enter_anonymous(database, cache), range(12)))
        blocks = _blocks(database)
        rows = len(williams_square(3))
        assert Counter(key for key, _ in blocks.values()) == dict.fromkeys(range(rows), 12 // rows)
        cells: Counter[tuple[int, int, int]] = Counter()
        for key, by_condition in blocks.values():
            assert set(by_condition) == {0, 1}
            for condition, drives in by_condition.items():
                order = scenario_order(3, "latin_square", key, condition)
                assert drives == [(index, SEEDS[index]) for index in order]
                assert [seed for _, seed in drives] == ordered_seeds(SEEDS, "latin_square", key, condition)
                cells.update((condition, position, seed) for position, (_, seed) in enumerate(drives))
        # every condition drove every scenario at every position equally often: 12 participants / 3 seeds
        assert cells == {(c, p, s): 4 for c in (0, 1) for p in range(3) for s in SEEDS}
    finally:
        database.dispose()


def test_scenario_rows_of_dropouts_are_released(tmp_path: Path):
    loaded = _order_study("latin_square")
    database = _database(f"sqlite:///{tmp_path / 'rows.sqlite3'}", loaded)
    cache = ProtocolCache()
    try:
        ids = [_enter_anonymous(database, cache) for _ in range(6)]
        keys = {pid: key for pid, (key, _) in _blocks(database).items()}
        assert [keys[pid] for pid in ids] == list(range(6))  # in order of entry while nobody drops out
        idle = utcnow() - timedelta(seconds=loaded.protocol.counterbalancing.release_inactive_after_s + 1)
        with database.session(write=True) as session:
            session.execute(update(Participant).where(Participant.scenario_order_index == 4).values(last_seen_at=idle))
        newcomer = _enter_anonymous(database, cache)
        assert _blocks(database)[newcomer][0] == 4
        row = Participant.scenario_order_index
        with database.session(write=True) as session:
            session.execute(update(Participant).where(row != 1).values(status=ParticipantStatus.COMPLETED))
            session.execute(update(Participant).where(row == 1).values(status=ParticipantStatus.DECLINED))
        latest = _enter_anonymous(database, cache)
        assert _blocks(database)[latest][0] == 1  # completed participants keep their rows, a declined one frees it
    finally:
        database.dispose()


def test_shuffled_orders_are_seeded_by_the_entry_number(tmp_path: Path):
    database = _database(f"sqlite:///{tmp_path / 'shuffled.sqlite3'}", _order_study("shuffled", ", order_seed: 7"))
    cache = ProtocolCache()
    try:
        ids = [_enter_anonymous(database, cache) for _ in range(8)]
        blocks = _blocks(database)
        assert [blocks[pid][0] for pid in ids] == list(range(8))
        listed = 0
        for key, by_condition in blocks.values():
            for condition, drives in by_condition.items():
                rng = shuffle_generator(7, key, condition)
                assert [seed for _, seed in drives] == ordered_seeds(SEEDS, "shuffled", key, condition, rng)
                assert all(SEEDS[index] == seed for index, seed in drives)
                listed += [index for index, _ in drives] == [0, 1, 2]
        assert listed < 16  # not the fixed order in disguise
    finally:
        database.dispose()


def test_a_protocol_that_says_nothing_drives_its_seeds_as_listed(tmp_path: Path, small_protocol: LoadedProtocol):
    assert small_protocol.protocol.episodes.order == "fixed"
    database = _database(f"sqlite:///{tmp_path / 'fixed.sqlite3'}", small_protocol)
    cache = ProtocolCache()
    try:
        for i in range(3):
            _enter(database, cache, f"p{i}")
        with database.session() as session:
            assert set(session.scalars(select(Participant.scenario_order_index))) == {0}
            episodes = session.scalars(select(Episode).where(Episode.is_practice.is_(False))).all()
            assert len(episodes) == 3 * 3 * 2
            assert all(e.scenario_index == e.episode_index and e.seed == [7, 8][e.episode_index] for e in episodes)
            practice = session.scalars(select(Episode).where(Episode.is_practice.is_(True))).all()
            assert {(e.scenario_index, e.seed) for e in practice} == {(0, 99)}
    finally:
        database.dispose()
