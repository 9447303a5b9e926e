"""The dashboard's drives: every episode of a study with where it runs, and a stored drive's timeline.

Both only read. Where an episode runs comes from its lease (owner and expiry, by the database's clock), so
on a multi-instance deployment the dashboard can tell a drive running on this instance (watchable through
it) from one running on another (docs/server.md, "Replay").
"""

from __future__ import annotations

from sqlalchemy import case, func, select
from sqlalchemy.orm import Session

from backend.server.db.models import Episode, Participant, Query, QueryStatus, Study
from backend.server.episodes.lease import database_now
from backend.server.episodes.replay import StoredEpisode
from backend.server.episodes.runner import FRAME_RATE_HZ
from backend.server.schemas import (
    EpisodeAdminPublic,
    EpisodeTimelinePublic,
    ReplayOptionPublic,
    ReplayQueryPublic,
    ReplayStepPublic,
)
from backend.server.ws.messages import ACTION_LABELS, ACTION_NAMES, query_id


def list_episodes(session: Session, study: Study, owner: str) -> list[EpisodeAdminPublic]:
    """The study's episodes that were started, in order of start; ``owner`` is this process's lease name."""
    now = database_now(session)
    asked = func.count(Query.id)
    answered = func.sum(case((Query.status == QueryStatus.ANSWERED, 1), else_=0))
    rows = session.execute(
        select(Episode, Participant, asked, answered)
        .join(Participant, Participant.id == Episode.participant_id)
        .outerjoin(Query, Query.episode_id == Episode.id)
        .where(Participant.study_id == study.id, Episode.started_at.is_not(None))
        .group_by(Episode.id, Participant.id)
        .order_by(Episode.started_at, Episode.id)
    ).all()
    out = []
    for episode, participant, questions, answers in rows:
        running_on = None
        live = episode.lease_owner is not None and episode.lease_expires_at is not None
        if live and episode.lease_expires_at is not None and episode.lease_expires_at > now:
            running_on = "this_instance" if episode.lease_owner == owner else "other_instance"
        out.append(
            EpisodeAdminPublic(
                episode_id=episode.public_id,
                participant_id=participant.public_id,
                is_pilot=participant.is_pilot,
                is_synthetic=participant.is_synthetic,
                page_id=episode.page_id,
                condition_id=episode.condition_id,
                method=episode.method,
                status=episode.status.value,
                started_at=episode.started_at,
                completed_at=episode.completed_at,
                questions=int(questions or 0),
                answered=int(answers or 0),
                running_on=running_on,
            )
        )
    return out


def _option(action: int) -> ReplayOptionPublic:
    name = ACTION_NAMES[action]
    return ReplayOptionPublic(action=name, label=ACTION_LABELS[name])


def timeline(stored: StoredEpisode) -> EpisodeTimelinePublic:
    """The executed steps and the queries of a stored drive, as the replay player lays them out."""
    steps = [
        ReplayStepPublic(step=d.step, action=ACTION_NAMES[d.action], label=ACTION_LABELS[ACTION_NAMES[d.action]])
        for d in stored.history
        if d.kind == "act" and d.action is not None
    ]
    queries = [
        ReplayQueryPublic(
            query_id=query_id(q.step, q.sub),
            step=q.step,
            sub=q.sub,
            t_s=q.t_s,
            left=_option(q.left_action),
            right=_option(q.right_action),
            status=q.status,
            chosen_side=q.chosen_side,
            chosen_action=ACTION_NAMES[q.chosen_action] if q.chosen_action is not None else None,
            response_time_ms=q.response_time_ms,
        )
        for q in stored.queries
    ]
    return EpisodeTimelinePublic(
        episode_id=stored.public_id,
        study_slug=stored.study_slug,
        status=stored.status,
        frames_stored=len(stored.ego_frames),
        frame_rate_hz=FRAME_RATE_HZ,
        steps=steps,
        queries=queries,
    )
