"""Episode leases across processes: one winner per claim, writes fenced by the lease, an append-only history.

The instances of a deployment share only the database, so these run on SQLite and on PostgreSQL; the
concurrent claims race real connections (threads with their own sessions), as two instances would.
"""

from __future__ import annotations

import threading
import time
import warnings
from datetime import datetime, timedelta

import pytest
from fastapi import FastAPI
from sqlalchemy import select

from backend.server.db.base import utcnow
from backend.server.db.engine import Database
from backend.server.db.models import EgoFrame, Episode, EpisodeLeaseEvent, EpisodeStatus, LeaseEventKind
from backend.server.episodes import store
from backend.server.episodes.lease import LeaseLostError, database_now
from backend.server.episodes.spec import FrameRow
from backend.server.errors import ConflictError
from backend.server.services.studies import ProtocolCache
from tests.deploy.leases import Tenure, lease_history, overlaps
from tests.server.episodes.conftest import MODEL

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient` is deprecated")


def _claim(db: Database, episode_id: int, owner: str, lease_s: float = 30.0) -> int:
    return store.claim(db, ProtocolCache(), episode_id, owner, lease_s, MODEL, True, task_prior="v2")[2]


def _row(db: Database, episode_id: int) -> Episode:
    with db.session() as session:
        return session.get_one(Episode, episode_id)


def test_concurrent_claims_have_exactly_one_winner(app: FastAPI, episode_id: int):
    db = app.state.interject.db
    barrier = threading.Barrier(4)
    results: dict[str, str] = {}

    def claim(owner: str) -> None:
        barrier.wait(timeout=10)
        try:
            _claim(db, episode_id, owner)
            results[owner] = "won"
        except ConflictError as exc:
            results[owner] = exc.code

    threads = [threading.Thread(target=claim, args=(f"instance-{i}",)) for i in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=30)
    assert sorted(results.values()) == ["episode_busy"] * 3 + ["won"]
    winner = next(owner for owner, result in results.items() if result == "won")
    row = _row(db, episode_id)
    assert (row.lease_owner, row.attempts) == (winner, 1)
    with db.session() as session:
        events = session.scalars(select(EpisodeLeaseEvent)).all()
    assert [(e.owner, e.kind, e.attempt) for e in events] == [(winner, LeaseEventKind.CLAIM, 1)]


def test_a_lease_is_taken_over_only_once_expired_and_the_old_owner_is_fenced_off(app: FastAPI, episode_id: int):
    db = app.state.interject.db
    assert _claim(db, episode_id, "a", lease_s=1.0) == 1
    with pytest.raises(ConflictError) as busy:
        _claim(db, episode_id, "b")
    assert busy.value.code == "episode_busy"
    assert _row(db, episode_id).attempts == 1  # a refused claim changes nothing
    assert store.renew(db, episode_id, "a", 1.0)
    deadline = time.monotonic() + 10
    while _row(db, episode_id).lease_expires_at > _db_now(db):
        assert time.monotonic() < deadline
        time.sleep(0.1)
    assert _claim(db, episode_id, "b") == 2

    row = FrameRow(0, 0.0, 0.0, 0.0, 25.0, 0.0, 0.0, 25.0, 1, None, False, True)
    with pytest.raises(LeaseLostError) as lost:
        store.store_frames(db, episode_id, "a", [row])
    assert lost.value.code == "episode_busy"
    with pytest.raises(LeaseLostError):
        store.finish(db, ProtocolCache(), episode_id, "a", EpisodeStatus.COMPLETED, utcnow())
    assert not store.renew(db, episode_id, "a", 30.0)
    store.release(db, episode_id, "a")  # not a's any more: nothing happens
    with db.session() as session:
        assert session.scalars(select(EgoFrame)).all() == []
    assert _row(db, episode_id).lease_owner == "b"
    store.store_frames(db, episode_id, "b", [row])
    store.release(db, episode_id, "b")
    assert _row(db, episode_id).lease_owner is None

    history = lease_history(db)
    assert [(t.owner, t.attempt, t.released) for t in history] == [("a", 1, False), ("b", 2, True)]
    assert history[0].end <= history[1].start
    assert overlaps(history) == []
    with db.session() as session:
        kinds = [e.kind.value for e in session.scalars(select(EpisodeLeaseEvent).order_by(EpisodeLeaseEvent.id))]
    assert kinds == ["claim", "renew", "claim", "release"]


def _db_now(db: Database) -> datetime:
    """The database's clock, as the leases read it."""
    with db.session() as session:
        return database_now(session)


def test_the_overlap_check_finds_two_owners_at_once():
    t0 = utcnow()
    a = Tenure(1, "a", 1, t0, t0 + timedelta(seconds=6), False)
    b_after = Tenure(1, "b", 2, t0 + timedelta(seconds=6), t0 + timedelta(seconds=9), True)
    b_during = Tenure(1, "b", 2, t0 + timedelta(seconds=5), t0 + timedelta(seconds=9), True)
    other_episode = Tenure(2, "b", 1, t0, t0 + timedelta(seconds=9), True)
    assert overlaps([a, b_after, other_episode]) == []
    assert overlaps([a, b_during]) == [(a, b_during)]
