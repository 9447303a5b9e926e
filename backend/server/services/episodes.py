"""Episodes as the participant API sees them, and the hook the episode workers call when one ends.

Episode rows are created at entry (one per episode page, with its condition, parameters and seed), so
the episode WebSocket only looks an episode up by its public id (scoped to the token's participant),
runs it, and calls :func:`finish_episode`, which moves the participant past the episode's page.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.server.db.models import Episode, EpisodeStatus, Participant
from backend.server.errors import ConflictError, NotFoundError
from backend.server.services.context import ParticipantContext, load_context
from backend.server.services.studies import ProtocolCache


def episodes_by_page(session: Session, participant_id: int) -> dict[str, Episode]:
    """A participant's episodes keyed by their plan page."""
    rows = session.scalars(select(Episode).where(Episode.participant_id == participant_id)).all()
    return {row.page_id: row for row in rows}


def participant_episode(session: Session, ctx: ParticipantContext, episode_id: str) -> Episode:
    """The episode with this public id if it belongs to this participant (another's is 'not found' too)."""
    episode = session.scalars(
        select(Episode).where(Episode.public_id == episode_id, Episode.participant_id == ctx.participant.id)
    ).one_or_none()
    if episode is None:
        raise NotFoundError("no such episode for this participant", code="episode_not_found")
    return episode


def finish_episode(
    session: Session,
    cache: ProtocolCache,
    episode: Episode,
    now: datetime,
    status: EpisodeStatus = EpisodeStatus.COMPLETED,
) -> ParticipantContext:
    """End an episode (completed or abandoned) and move its participant past its page; commits.

    Called by the episode worker once the last frame and decision are stored. Ending an episode twice
    with the same status is a no-op, so a worker that retries after a lost acknowledgement is safe.
    """
    if status not in (EpisodeStatus.COMPLETED, EpisodeStatus.ABANDONED):
        raise ValueError(f"an episode ends completed or abandoned, not {status}")
    participant = session.scalars(
        select(Participant).where(Participant.id == episode.participant_id).with_for_update()
    ).one()
    ctx = load_context(session, participant, cache)
    if episode.status in (EpisodeStatus.COMPLETED, EpisodeStatus.ABANDONED):
        if episode.status != status:
            raise ConflictError(f"episode already ended as {episode.status.value}", code="episode_ended")
        return ctx
    episode.status = status
    episode.completed_at = now
    episode.lease_owner = None
    episode.lease_expires_at = None
    if ctx.current_page.id == episode.page_id:
        ctx.advance(now)
    participant.last_seen_at = now
    session.commit()
    return ctx
