"""The episode tables, as the runner writes them: leases, decisions, queries, answers, ego frames, step
features, events.

Blocking SQLAlchemy calls, run off the event loop (``asyncio.to_thread``). Each function is one
transaction; an answer is committed before the runner acknowledges it. Every write of a running episode
names its lease ``owner`` and first holds the lease in the same transaction (:mod:`.lease`), so a process
that lost the episode to another one cannot write to it any more. Writes are idempotent where a
retry or a resumed episode can repeat them: a decision is keyed by (episode, step, sub), a query by its
decision, ego frames and step features by their index, an answer by the query (same answer again: a
duplicate; another answer: a conflict).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.server.db.engine import Database
from backend.server.db.models import (
    ClientEvent,
    Decision,
    DecisionKind,
    EgoFrame,
    Episode,
    EpisodeStatus,
    Participant,
    Query,
    QueryStatus,
    ScreenSide,
    StepFeatures,
)
from backend.server.episodes import lease
from backend.server.episodes.spec import DecisionOut, EpisodeSpec, FeatureRow, FrameRow, StoredDecision
from backend.server.errors import AuthenticationError, ConflictError
from backend.server.protocol import Condition, Protocol
from backend.server.ratelimit import RateLimits
from backend.server.services.context import load_context
from backend.server.services.episodes import finish_episode, participant_episode
from backend.server.services.events import check_event_quota
from backend.server.services.studies import ProtocolCache
from backend.server.tokens import digest
from backend.server.ws.messages import CloseReason, EventMessage


@dataclass(frozen=True)
class EpisodeAccess:
    """An authenticated connection's episode, with what the hello message and the spec need."""

    episode_id: int
    public_id: str
    participant_id: int
    page_id: str
    block_label: str | None
    is_practice: bool
    duration_s: float
    countdown_s: float
    protocol: Protocol
    is_synthetic: bool = False
    """A simulated participant (interject bots): its drive may stream faster than real time."""


def authenticate(db: Database, cache: ProtocolCache, token: str, public_id: str) -> EpisodeAccess:
    """The token's episode ``public_id``, if it is theirs, open (its page reached) and not over."""
    with db.session() as session:
        participant = session.scalars(
            select(Participant).where(Participant.token_sha256 == digest(token))
        ).one_or_none()
        if participant is None:
            raise AuthenticationError("unknown or replaced participant token", code="unknown_token")
        ctx = load_context(session, participant, cache)
        episode = participant_episode(session, ctx, public_id)
        index, _ = ctx.page(episode.page_id)
        ctx.require_open(index)
        if episode.status in (EpisodeStatus.COMPLETED, EpisodeStatus.ABANDONED):
            raise ConflictError(f"this drive is over ({episode.status.value})", code="episode_ended")
        label = ctx.protocol.label_for_block(episode.block_index) if episode.block_index is not None else None
        return EpisodeAccess(
            episode.id,
            episode.public_id,
            participant.id,
            episode.page_id,
            label,
            episode.is_practice,
            episode.duration_s,
            ctx.protocol.episodes.countdown_s,
            ctx.protocol,
            participant.is_synthetic,
        )


def claim(
    db: Database,
    cache: ProtocolCache,
    episode_id: int,
    owner: str,
    lease_s: float,
    model_sha256: str,
    fast_road: bool,
    *,
    task_prior: str,
) -> tuple[EpisodeSpec, list[StoredDecision], int]:
    """Take the episode's lease and return its spec, its stored decisions and the attempt number.

    A lease held by another owner that has not expired refuses the claim (409 ``episode_busy``): one
    process runs an episode at a time (:func:`.lease.acquire`). The first claim stamps the hypothesis
    library, the model and its task prior on the row; later claims must find the same model (a replay with
    other weights would not be the same episode). A refused claim changes nothing.
    """
    with db.session(write=True) as session:
        claimed = lease.acquire(session, episode_id, owner, lease_s)
        episode, now = claimed.episode, claimed.now
        ctx = load_context(session, session.get_one(Participant, episode.participant_id), cache)
        protocol = ctx.protocol
        if episode.model_sha256 is None:
            episode.hypotheses_seed = protocol.hypotheses.seed
            episode.hypotheses_count = protocol.hypotheses.count
            episode.model_sha256 = model_sha256
            episode.task_prior = task_prior
            episode.started_at = now
        elif episode.model_sha256 != model_sha256:
            raise ConflictError(
                "this drive was started with another driving model and cannot be continued",
                code=CloseReason.MODEL_CHANGED,
            )
        if episode.hypotheses_seed is None or episode.hypotheses_count is None:
            raise RuntimeError(f"episode {episode.id} has a model but no hypothesis library")
        episode.status = EpisodeStatus.RUNNING
        spec = episode_spec(session, protocol, episode, fast_road)
        history = stored_history(session, episode.id)
        session.commit()
        return spec, history, claimed.attempt


def episode_spec(session: Session, protocol: Protocol, episode: Episode, fast_road: bool) -> EpisodeSpec:
    """The spec of a claimed (or, for a replay, stored) episode: everything that determines its drive."""
    if episode.hypotheses_seed is None or episode.hypotheses_count is None:
        raise RuntimeError(f"episode {episode.id} has no hypothesis library (it was never started)")
    return EpisodeSpec(
        seed=episode.seed,
        stream_key=episode.id,
        duration_s=episode.duration_s,
        method=episode.method,
        parameter=_condition(protocol, episode).parameter,
        beta=episode.beta,
        repeat_rule=episode.repeat_rule,
        hypotheses_seed=episode.hypotheses_seed,
        hypotheses_count=episode.hypotheses_count,
        initial_belief=_block_belief(session, episode),
        fast_road=fast_road,
        safety_steps=protocol.episodes.safety_filter_steps,
    )


def _condition(protocol: Protocol, episode: Episode) -> Condition:
    if episode.is_practice and protocol.practice is not None:
        return protocol.practice.condition
    return next(c for c in protocol.conditions if c.id == episode.condition_id)


def _block_belief(session: Session, episode: Episode) -> tuple[float, ...] | None:
    """The posterior after the last answer in the block's earlier episodes: the car keeps learning in a block."""
    if episode.block_index is None:
        return None
    belief = session.scalars(
        select(Query.belief_after)
        .join(Episode, Episode.id == Query.episode_id)
        .join(Decision, Decision.id == Query.decision_id)
        .where(
            Episode.participant_id == episode.participant_id,
            Episode.block_index == episode.block_index,
            Episode.episode_index < episode.episode_index,
            Query.status == QueryStatus.ANSWERED,
        )
        .order_by(Episode.episode_index.desc(), Decision.step_index.desc(), Decision.sub_index.desc())
        .limit(1)
    ).first()
    return tuple(belief) if belief is not None else None


def stored_history(session: Session, episode_id: int) -> list[StoredDecision]:
    """The episode's stored decisions in order, each with what became of its query."""
    rows = session.execute(
        select(Decision, Query)
        .outerjoin(Query, Query.decision_id == Decision.id)
        .where(Decision.episode_id == episode_id)
        .order_by(Decision.step_index, Decision.sub_index)
    ).all()
    history = []
    for decision, query in rows:
        history.append(
            StoredDecision(
                decision.step_index,
                decision.sub_index,
                decision.kind.value,
                decision.action,
                _stored_pair(decision),
                query.chosen_action if query is not None else None,
                query is not None and query.status is QueryStatus.TIMED_OUT,
            )
        )
    return history


def renew(db: Database, episode_id: int, owner: str, lease_s: float) -> bool:
    """Extend the lease; False if this owner no longer holds it."""
    with db.session(write=True) as session:
        return lease.renew(session, episode_id, owner, lease_s)


def release(db: Database, episode_id: int, owner: str) -> None:
    """Give the lease up (the episode stays running until it is resumed and finished)."""
    with db.session(write=True) as session:
        lease.release(session, episode_id, owner)


def store_decision(db: Database, episode_id: int, owner: str, out: DecisionOut, now: datetime) -> int:
    """Insert a decision (once: a repeat at the same step and sub-index returns the stored row's id)."""
    with db.session(write=True) as session:
        lease.hold(session, episode_id, owner)
        return _decision(session, episode_id, out, now)


def _stored_pair(decision: Decision) -> tuple[int, int] | None:
    """The pair a stored query decision asked (None for an act decision)."""
    if decision.kind is not DecisionKind.QUERY:
        return None
    if decision.query_a is None or decision.query_b is None:
        raise RuntimeError(f"query decision {decision.id} is stored without its pair")
    return decision.query_a, decision.query_b


def _decision(session: Session, episode_id: int, out: DecisionOut, now: datetime) -> int:
    existing = session.scalars(
        select(Decision).where(
            Decision.episode_id == episode_id, Decision.step_index == out.step, Decision.sub_index == out.sub
        )
    ).one_or_none()
    if existing is not None:
        if existing.kind.value != out.kind or (out.kind == "act" and existing.action != out.action):
            raise ConflictError(f"decision {out.step}.{out.sub} is stored differently", code="decision_conflict")
        return existing.id
    query = out.kind == "query"
    row = Decision(
        episode_id=episode_id,
        step_index=out.step,
        sub_index=out.sub,
        t_s=out.t_s,
        kind=DecisionKind(out.kind),
        action=None if query else out.action,
        query_a=out.query_pair[0] if query else None,
        query_b=out.query_pair[1] if query else None,
        value=out.value,
        scores=out.scores,
        belief_before=out.belief_before,
        created_at=now,
    )
    session.add(row)
    session.flush()
    return row.id


def open_query(db: Database, episode_id: int, owner: str, decision_id: int, out: DecisionOut, now: datetime) -> None:
    """Store the query of a query decision (once: a resumed, re-shown query keeps its row and first shown_at)."""
    with db.session(write=True) as session:
        lease.hold(session, episode_id, owner)
        if session.scalars(select(Query.id).where(Query.decision_id == decision_id)).first() is not None:
            return
        session.add(
            Query(
                episode_id=episode_id,
                decision_id=decision_id,
                action_a=out.query_pair[0],
                action_b=out.query_pair[1],
                left_action=out.left_action,
                right_action=out.right_action,
                status=QueryStatus.OPEN,
                shown_at=now,
                belief_before=out.belief_before,
            )
        )


def _query(session: Session, episode_id: int, step: int, sub: int) -> Query | None:
    return session.scalars(
        select(Query)
        .join(Decision, Decision.id == Query.decision_id)
        .where(Query.episode_id == episode_id, Decision.step_index == step, Decision.sub_index == sub)
        .with_for_update()
    ).one_or_none()


def bounded_response_time_ms(client_ms: float, shown_at: datetime, received_at: datetime) -> float:
    """The response time to store: the browser's measure when it fits in the server's, else the server's.

    The browser shows the options after the server sent them and answers before the server receives the
    answer, so its interval lies within the server's (``shown_at`` to ``received_at``). A client figure
    outside that (a slow clock, or a client that reports what it likes) is replaced by the server's own.
    """
    server_ms = max(0.0, (received_at - shown_at).total_seconds() * 1000)
    return client_ms if 0 <= client_ms <= server_ms else server_ms


def commit_answer(
    db: Database,
    episode_id: int,
    owner: str,
    step: int,
    sub: int,
    side: str,
    client_response_time_ms: float,
    answer_id: str,
    belief_after: dict[int, list[float]] | None,
    now: datetime,
) -> tuple[int, bool]:
    """Store an answer; returns (chosen action, whether it was a duplicate of the stored answer).

    ``belief_after`` is None when the runner has no open query there: then only a resend of the stored
    answer is accepted (a duplicate); anything else is refused (409). A process that lost the lease stores
    nothing and acknowledges nothing (:class:`.lease.LeaseLostError`). The response time stored is bounded
    by the server's clock (:func:`bounded_response_time_ms`).
    """
    with db.session(write=True) as session:
        lease.hold(session, episode_id, owner)
        query = _query(session, episode_id, step, sub)
        if query is None:
            raise ConflictError("there is no such question in this drive", code="query_not_open")
        chosen = query.left_action if side == "left" else query.right_action
        if query.status is QueryStatus.ANSWERED:
            if query.chosen_side != ScreenSide(side):
                raise ConflictError("this question was answered with the other option", code="already_answered")
            return chosen, True
        if query.status is QueryStatus.TIMED_OUT:
            raise ConflictError("this question timed out", code="query_closed")
        if belief_after is None:
            raise ConflictError("this question is not open", code="query_not_open")
        query.status = QueryStatus.ANSWERED
        query.chosen_action = chosen
        query.chosen_side = ScreenSide(side)
        query.response_time_ms = bounded_response_time_ms(client_response_time_ms, query.shown_at, now)
        query.answered_at = now
        query.belief_after = belief_after[chosen]
        query.idempotency_key = answer_id
        session.commit()
        return chosen, False


def time_out_query(
    db: Database, episode_id: int, owner: str, step: int, sub: int, forced: DecisionOut | None, now: datetime
) -> None:
    """Close an unanswered query and store the decision that acts instead (if any), in one transaction."""
    with db.session(write=True) as session:
        lease.hold(session, episode_id, owner)
        query = _query(session, episode_id, step, sub)
        if query is None or query.status is not QueryStatus.OPEN:
            raise ConflictError("this question is not open", code="query_not_open")
        query.status = QueryStatus.TIMED_OUT
        if forced is not None:
            _decision(session, episode_id, forced, now)


def store_frames(
    db: Database, episode_id: int, owner: str, rows: list[FrameRow], features: Sequence[FeatureRow] = ()
) -> None:
    """Insert the ego rows and step features not stored yet, in one transaction under the lease.

    A resumed episode replays steps whose rows may exist: only rows past the last stored frame, and steps past
    the last stored step, are written.
    """
    if not rows and not features:
        return
    with db.session(write=True) as session:
        lease.hold(session, episode_id, owner)
        stored = session.scalar(select(func.max(EgoFrame.frame_index)).where(EgoFrame.episode_id == episode_id))
        start = -1 if stored is None else stored
        session.add_all(EgoFrame(episode_id=episode_id, **row.__dict__) for row in rows if row.frame_index > start)
        stored = session.scalar(select(func.max(StepFeatures.step_index)).where(StepFeatures.episode_id == episode_id))
        start = -1 if stored is None else stored
        session.add_all(
            StepFeatures(episode_id=episode_id, **row.__dict__) for row in features if row.step_index > start
        )


def finish(
    db: Database, cache: ProtocolCache, episode_id: int, owner: str, status: EpisodeStatus, now: datetime
) -> str:
    """End the episode (moves the participant on, gives the lease up); returns their current page id."""
    with db.session(write=True) as session:
        episode = lease.hold(session, episode_id, owner)
        lease.clear(session, episode, owner)
        return finish_episode(session, cache, episode, now, status).current_page.id


def counts(db: Database, episode_id: int) -> tuple[int, int]:
    """(questions asked, questions answered) in the episode."""
    with db.session() as session:
        asked = session.scalar(select(func.count()).select_from(Query).where(Query.episode_id == episode_id))
        answered = session.scalar(
            select(func.count())
            .select_from(Query)
            .where(Query.episode_id == episode_id, Query.status == QueryStatus.ANSWERED)
        )
        return int(asked or 0), int(answered or 0)


def record_event(
    db: Database, access: EpisodeAccess, event: EventMessage, now: datetime, limits: RateLimits, quota: int
) -> bool:
    """Store a client event once per event_id; False if it was stored already.

    The participant's event budgets apply as on the HTTP route (429 :class:`RateLimitedError`, nothing stored).
    """
    with db.session(write=True) as session:
        known = session.scalars(
            select(ClientEvent.id).where(
                ClientEvent.participant_id == access.participant_id, ClientEvent.client_event_id == event.event_id
            )
        ).first()
        if known is not None:
            return False
        check_event_quota(session, access.participant_id, 1, quota)
        limits.spend_events(access.participant_id, 1)
        session.add(
            ClientEvent(
                participant_id=access.participant_id,
                episode_id=access.episode_id,
                client_event_id=event.event_id,
                kind=event.kind,
                page_id=access.page_id,
                client_time_ms=event.client_time_ms,
                detail=event.detail,
                received_at=now,
            )
        )
        return True
