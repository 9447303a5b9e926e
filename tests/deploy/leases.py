"""Reading the lease history (``episode_lease_events``) back as tenures, and checking no two ever overlapped."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import select

from backend.server.db.engine import Database
from backend.server.db.models import EpisodeLeaseEvent, LeaseEventKind


@dataclass
class Tenure:
    """One owner's hold on one episode: from its claim to its release, or to the last expiry it renewed to."""

    episode_id: int
    owner: str
    attempt: int
    start: datetime
    end: datetime | None
    released: bool


def tenures(events: list[EpisodeLeaseEvent]) -> list[Tenure]:
    """Tenures in claim order (events in id order, i.e. commit order of their transactions per episode)."""
    open_by_episode: dict[int, Tenure] = {}
    out: list[Tenure] = []
    for event in sorted(events, key=lambda e: e.id):
        current = open_by_episode.get(event.episode_id)
        if event.kind is LeaseEventKind.CLAIM:
            tenure = Tenure(event.episode_id, event.owner, event.attempt, event.at, event.expires_at, False)
            open_by_episode[event.episode_id] = tenure
            out.append(tenure)
        elif current is None or current.owner != event.owner:
            raise AssertionError(f"{event.kind.value} by {event.owner} of episode {event.episode_id} without its claim")
        elif event.kind is LeaseEventKind.RENEW:
            current.end = event.expires_at
        else:
            current.end = event.at
            current.released = True
            del open_by_episode[event.episode_id]
    return out


def overlaps(all_tenures: list[Tenure]) -> list[tuple[Tenure, Tenure]]:
    """Pairs of tenures of one episode by different owners whose time intervals intersect."""
    found = []
    by_episode: dict[int, list[Tenure]] = {}
    for tenure in all_tenures:
        by_episode.setdefault(tenure.episode_id, []).append(tenure)
    for group in by_episode.values():
        for index, first in enumerate(group):
            for second in group[index + 1 :]:
                if first.owner == second.owner:
                    continue
                first_end = first.end or first.start
                second_end = second.end or second.start
                if first.start < second_end and second.start < first_end:
                    found.append((first, second))
    return found


def lease_history(database: Database) -> list[Tenure]:
    with database.session() as session:
        return tenures(list(session.scalars(select(EpisodeLeaseEvent))))
