"""Episode leases: one server process runs an episode at a time, across processes and machines.

An episode row carries ``lease_owner`` and ``lease_expires_at``. A claim is one conditional ``UPDATE ...
WHERE id = :id AND (lease free OR expired OR ours)``: on PostgreSQL the row lock the UPDATE takes makes two
concurrent claims serialise, and the second re-checks the condition against the first one's committed row,
so it cannot win too (SQLite serialises writers with ``BEGIN IMMEDIATE``). Times come from the database's
clock (``clock_timestamp()`` on PostgreSQL), so instances on machines whose clocks disagree still agree on
when a lease ends.

Every write the runner makes during an episode first *holds* the lease (:func:`hold`: the row locked, the
owner checked in the same transaction), so a process that lost its lease while stalled cannot store a
decision or acknowledge an answer after another process took the episode over; its next renewal fails
and it stops. Claims, renewals and releases are appended to ``episode_lease_events`` (the lease history).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import CursorResult, func, or_, select, update
from sqlalchemy.orm import Session

from backend.server.db.base import utcnow
from backend.server.db.models import Episode, EpisodeLeaseEvent, LeaseEventKind
from backend.server.errors import ConflictError
from backend.server.ws.messages import CloseReason


class LeaseLostError(ConflictError):
    """This process no longer holds the episode's lease (another one took it over): stop, the browser reconnects.

    Its code is ``episode_busy`` so that the browser treats it like a claim refused while another
    connection's lease runs: reconnect, and land on whoever runs the episode now.
    """

    def __init__(self, detail: str = "another server runs this drive now; reconnect") -> None:
        super().__init__(detail, code=CloseReason.EPISODE_BUSY)


def database_now(session: Session) -> datetime:
    """Now by the database's clock (PostgreSQL), or this machine's (SQLite: one machine by construction).

    ``clock_timestamp()`` rather than ``now()``: the latter is the transaction's start, which can be long
    before a claim that waited for a row lock.
    """
    if session.get_bind().dialect.name == "postgresql":
        now: datetime = session.execute(select(func.clock_timestamp())).scalar_one()
        return now
    return utcnow()


@dataclass(frozen=True)
class Claimed:
    """A won claim: the episode row (locked until the transaction ends), the time and the attempt number."""

    episode: Episode
    now: datetime
    attempt: int


def acquire(session: Session, episode_id: int, owner: str, lease_s: float) -> Claimed:
    """Take the lease if it is free, expired or already ours; otherwise 409 ``episode_busy`` (with the wait).

    The caller commits (the claim and the history row are one transaction with whatever it stamps on the
    episode).
    """
    now = database_now(session)
    expires = now + timedelta(seconds=lease_s)
    result = session.execute(
        update(Episode)
        .where(
            Episode.id == episode_id,
            or_(Episode.lease_owner.is_(None), Episode.lease_owner == owner, Episode.lease_expires_at <= now),
        )
        .values(lease_owner=owner, lease_expires_at=expires, attempts=Episode.attempts + 1)
        .execution_options(synchronize_session=False)
    )
    if not isinstance(result, CursorResult):  # what an UPDATE returns; Session.execute is typed for any statement
        raise TypeError(f"an UPDATE returned {type(result).__name__}, not a CursorResult with a rowcount")
    if result.rowcount != 1:
        held_until = session.scalar(select(Episode.lease_expires_at).where(Episode.id == episode_id))
        wait = max(0.0, (held_until - now).total_seconds()) if held_until is not None else 0.0
        raise ConflictError(
            f"the drive is open in another connection; retry in {wait:.0f} s", code=CloseReason.EPISODE_BUSY
        )
    episode = session.scalars(select(Episode).where(Episode.id == episode_id).execution_options(populate_existing=True))
    row = episode.one()
    _record(session, row.id, owner, row.attempts, LeaseEventKind.CLAIM, now, expires)
    return Claimed(row, now, row.attempts)


def renew(session: Session, episode_id: int, owner: str, lease_s: float) -> bool:
    """Extend our lease; False if another owner holds it now (or the episode ended and cleared it)."""
    now = database_now(session)
    expires = now + timedelta(seconds=lease_s)
    result = session.execute(
        update(Episode)
        .where(Episode.id == episode_id, Episode.lease_owner == owner)
        .values(lease_expires_at=expires)
        .returning(Episode.attempts)
    )
    attempt = result.scalar_one_or_none()
    if attempt is None:
        return False
    _record(session, episode_id, owner, attempt, LeaseEventKind.RENEW, now, expires)
    return True


def hold(session: Session, episode_id: int, owner: str) -> Episode:
    """Lock the episode row and check we still own it (else :class:`LeaseLostError`); the write follows.

    An expired lease nobody took is still ours: nobody else can have written since.
    """
    episode = session.scalars(select(Episode).where(Episode.id == episode_id).with_for_update()).one()
    if episode.lease_owner != owner:
        raise LeaseLostError()
    return episode


def clear(session: Session, episode: Episode, owner: str) -> None:
    """Give the lease of a held (locked) episode up, in the caller's transaction (the episode's end does)."""
    if episode.lease_owner != owner:
        return
    _record(session, episode.id, owner, episode.attempts, LeaseEventKind.RELEASE, database_now(session), None)
    episode.lease_owner = None
    episode.lease_expires_at = None


def release(session: Session, episode_id: int, owner: str) -> bool:
    """Give our lease up (the episode stays running until someone resumes and finishes it)."""
    result = session.execute(
        update(Episode)
        .where(Episode.id == episode_id, Episode.lease_owner == owner)
        .values(lease_owner=None, lease_expires_at=None)
        .returning(Episode.attempts)
    )
    attempt = result.scalar_one_or_none()
    if attempt is None:
        return False
    _record(session, episode_id, owner, attempt, LeaseEventKind.RELEASE, database_now(session), None)
    return True


def _record(
    session: Session,
    episode_id: int,
    owner: str,
    attempt: int,
    kind: LeaseEventKind,
    at: datetime,
    expires_at: datetime | None,
) -> None:
    session.add(
        EpisodeLeaseEvent(episode_id=episode_id, owner=owner, attempt=attempt, kind=kind, at=at, expires_at=expires_at)
    )
