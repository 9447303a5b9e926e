"""Client events (focus, blur, visibility, reconnects): a resent batch stores each event once.

Events are the one thing a participant can send without end, so each participant has a rate
(``rate_limit_events``, shared with the episode socket's events) and a total (``max_events_per_participant``);
past either, the batch is refused whole (429) and nothing is stored.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.server.db.models import ClientEvent, Episode
from backend.server.errors import NotFoundError, RateLimitedError
from backend.server.ratelimit import RateLimits
from backend.server.schemas import ClientEventsCreate, ClientEventsPublic
from backend.server.services.context import ParticipantContext


def check_event_quota(session: Session, participant_id: int, new: int, quota: int) -> None:
    """Refuse (429) ``new`` events that would take the participant's stored events past ``quota``."""
    stored = session.scalar(
        select(func.count()).select_from(ClientEvent).where(ClientEvent.participant_id == participant_id)
    )
    if int(stored or 0) + new > quota:
        raise RateLimitedError(
            f"this participant has sent the most events the study stores ({quota}); later ones are not kept",
            code="event_quota_reached",
        )


def record_events(
    session: Session,
    ctx: ParticipantContext,
    body: ClientEventsCreate,
    now: datetime,
    limits: RateLimits,
    quota: int,
) -> ClientEventsPublic:
    """Store the batch's new events; events already stored (same event_id) are counted, not stored again."""
    participant_id = ctx.participant.id
    episode_ids = {event.episode_id for event in body.events if event.episode_id is not None}
    episodes = dict(
        session.execute(
            select(Episode.public_id, Episode.id).where(
                Episode.participant_id == participant_id, Episode.public_id.in_(episode_ids)
            )
        ).all()
    )
    missing = episode_ids - episodes.keys()
    if missing:
        raise NotFoundError("an event names an episode that is not yours", code="episode_not_found")
    page_ids = {page.id for page in ctx.plan}
    unknown_pages = {event.page_id for event in body.events if event.page_id is not None} - page_ids
    if unknown_pages:
        raise NotFoundError(
            f"an event names a page not in your plan: {sorted(unknown_pages)[0]!r}", code="page_not_found"
        )
    wanted = {event.event_id for event in body.events}
    known = set(
        session.scalars(
            select(ClientEvent.client_event_id).where(
                ClientEvent.participant_id == participant_id, ClientEvent.client_event_id.in_(wanted)
            )
        ).all()
    )
    new = len({event.event_id for event in body.events} - known)
    if new:
        check_event_quota(session, participant_id, new, quota)
        limits.spend_events(participant_id, new)
    stored = 0
    for event in body.events:
        if event.event_id in known:
            continue
        known.add(event.event_id)
        session.add(
            ClientEvent(
                participant_id=participant_id,
                episode_id=episodes.get(event.episode_id) if event.episode_id is not None else None,
                client_event_id=event.event_id,
                kind=event.kind,
                page_id=event.page_id,
                client_time_ms=event.client_time_ms,
                detail=event.detail,
                received_at=now,
            )
        )
        stored += 1
    session.commit()
    return ClientEventsPublic(stored=stored, duplicates=len(body.events) - stored)
