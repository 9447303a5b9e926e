"""The researcher's view of a study: participants and their progress, drop-outs, balance, links, summary.

Pilot participants (pilot links) are counted apart: the study's counts, balance, progress and summary are the
real participants', so a pilot run before opening the study leaves what the dashboard shows as it was.
"""

from __future__ import annotations

import statistics
from collections import Counter
from datetime import datetime, timedelta

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.server.assignment import condition_orders
from backend.server.db.models import (
    ConditionAssignment,
    EntryLink,
    Episode,
    EpisodeStatus,
    Participant,
    ParticipantStatus,
    Query,
    Study,
    SurveyAnswer,
    SurveyKind,
)
from backend.server.plan import build_plan
from backend.server.protocol import Protocol
from backend.server.schemas import (
    ConditionAdminPublic,
    ConditionProgressPublic,
    LikertSummaryPublic,
    LinkPublic,
    LinksPublic,
    OrderProgressPublic,
    ParticipantAdminPublic,
    StudyAdminPublic,
    StudyDetailPublic,
    StudySummaryPublic,
)
from backend.server.services.context import condition_order
from backend.server.services.studies import ProtocolCache
from backend.server.tokens import digest, new_link_code

LIVE_WINDOW = timedelta(minutes=2)
STATUSES = [status.value for status in ParticipantStatus]


def effective_status(participant: Participant, protocol: Protocol, now: datetime) -> str:
    """The stored status, with active participants idle past the protocol's limit shown as dropped."""
    idle = now - participant.last_seen_at
    if participant.status == ParticipantStatus.ACTIVE and idle.total_seconds() > (
        protocol.counterbalancing.release_inactive_after_s
    ):
        return ParticipantStatus.DROPPED.value
    return participant.status.value


def _participants(session: Session, study: Study, pilots: bool = False) -> list[Participant]:
    """The study's participants (``pilots``: its pilot participants instead)."""
    return list(
        session.scalars(
            select(Participant)
            .where(Participant.study_id == study.id, Participant.is_pilot.is_(pilots))
            .order_by(Participant.id)
        )
    )


def _all_participants(session: Session, study: Study) -> list[Participant]:
    return list(session.scalars(select(Participant).where(Participant.study_id == study.id).order_by(Participant.id)))


def _status_counts(participants: list[Participant], protocol: Protocol, now: datetime) -> dict[str, int]:
    counts = Counter(effective_status(p, protocol, now) for p in participants)
    return {status: counts.get(status, 0) for status in STATUSES}


def study_admin(session: Session, study: Study, protocol: Protocol, now: datetime) -> StudyAdminPublic:
    return StudyAdminPublic(
        slug=study.slug,
        title=study.title,
        protocol_sha256=study.protocol_sha256,
        is_open=study.is_open,
        created_at=study.created_at,
        participants=_status_counts(_participants(session, study), protocol, now),
        pilots=_status_counts(_participants(session, study, pilots=True), protocol, now),
    )


def list_studies(session: Session, cache: ProtocolCache, now: datetime) -> list[StudyAdminPublic]:
    studies = session.scalars(select(Study).order_by(Study.id)).all()
    return [study_admin(session, study, cache.protocol_of(study), now) for study in studies]


def _episode_counts(session: Session, study: Study) -> dict[str, Counter[str]]:
    rows = session.execute(
        select(Episode.condition_id, Episode.status, func.count())
        .join(Participant, Participant.id == Episode.participant_id)
        .where(Participant.study_id == study.id, Participant.is_pilot.is_(False), Episode.is_practice.is_(False))
        .group_by(Episode.condition_id, Episode.status)
    ).all()
    counts: dict[str, Counter[str]] = {}
    for condition_id, status, count in rows:
        counts.setdefault(condition_id, Counter())[status.value] += count
    return counts


def study_detail(session: Session, study: Study, protocol: Protocol, now: datetime) -> StudyDetailPublic:
    participants = _participants(session, study)
    orders = condition_orders(len(protocol.conditions), protocol.counterbalancing.scheme)
    per_order = {index: Counter[str]() for index in range(len(orders))}
    for participant in participants:
        per_order.setdefault(participant.order_index, Counter())[effective_status(participant, protocol, now)] += 1
    rated = dict(
        session.execute(
            select(ConditionAssignment.condition_id, func.count(func.distinct(SurveyAnswer.participant_id)))
            .join(
                SurveyAnswer,
                (SurveyAnswer.participant_id == ConditionAssignment.participant_id)
                & (SurveyAnswer.block_index == ConditionAssignment.block_index),
            )
            .join(Participant, Participant.id == ConditionAssignment.participant_id)
            .where(
                Participant.study_id == study.id,
                Participant.is_pilot.is_(False),
                SurveyAnswer.survey == SurveyKind.BLOCK,
            )
            .group_by(ConditionAssignment.condition_id)
        ).all()
    )
    episodes = _episode_counts(session, study)
    live = sum(1 for p in participants if p.status == ParticipantStatus.ACTIVE and now - p.last_seen_at <= LIVE_WINDOW)
    running = sum(counts.get(EpisodeStatus.RUNNING.value, 0) for counts in episodes.values())
    base = study_admin(session, study, protocol, now)
    return StudyDetailPublic(
        **base.model_dump(),
        protocol_text=study.protocol_text,
        counterbalancing=protocol.counterbalancing.scheme,
        conditions=[
            ConditionAdminPublic(
                id=c.id, method=c.method, parameters=c.parameters, beta=c.beta, repeat_rule=c.repeat_rule.value
            )
            for c in protocol.conditions
        ],
        orders=[
            OrderProgressPublic(
                order_index=index,
                conditions=[protocol.conditions[i].id for i in order],
                completed=per_order[index].get("completed", 0),
                active=per_order[index].get("active", 0),
                dropped=per_order[index].get("dropped", 0),
                declined=per_order[index].get("declined", 0),
                screened_out=per_order[index].get("screened_out", 0),
            )
            for index, order in enumerate(orders)
        ],
        condition_progress=[
            ConditionProgressPublic(
                condition_id=c.id,
                blocks_rated=rated.get(c.id, 0),
                episodes={s.value: episodes.get(c.id, Counter()).get(s.value, 0) for s in EpisodeStatus},
            )
            for c in protocol.conditions
        ],
        live_participants=live,
        running_episodes=running,
    )


def list_participants(
    session: Session, study: Study, protocol: Protocol, now: datetime
) -> list[ParticipantAdminPublic]:
    rows = []
    for participant in _all_participants(session, study):
        order = condition_order(session, participant, protocol)
        plan = build_plan(protocol, order)
        rows.append(
            ParticipantAdminPublic(
                participant_id=participant.public_id,
                entry_kind=participant.entry_kind.value,
                external_id=participant.external_id,
                status=effective_status(participant, protocol, now),
                order_index=participant.order_index,
                condition_order=[protocol.conditions[i].id for i in order],
                page_index=participant.page_index,
                pages_total=len(plan),
                current_page_id=plan[min(participant.page_index, len(plan) - 1)].id,
                entry_count=participant.entry_count,
                attention_check_passed=participant.attention_check_passed,
                is_synthetic=participant.is_synthetic,
                is_pilot=participant.is_pilot,
                screening_round_trip_ms=participant.screening_round_trip_ms,
                screening_throughput_mbit_s=participant.screening_throughput_mbit_s,
                screening_viewport=_viewport(participant),
                screening_touch_only=participant.screening_touch_only,
                screening_failed=participant.screening_failed,
                entered_at=participant.entered_at,
                last_seen_at=participant.last_seen_at,
                completed_at=participant.completed_at,
            )
        )
    return rows


def _viewport(participant: Participant) -> str | None:
    width, height = participant.screening_viewport_width_px, participant.screening_viewport_height_px
    return None if width is None or height is None else f"{width} x {height}"


def create_links(
    session: Session,
    study: Study,
    count: int,
    note: str | None,
    base_url: str,
    synthetic: bool = False,
    pilot: bool = False,
) -> LinksPublic:
    """New one-time links; their codes are returned now and only hashed in the database. Synthetic links (the
    only way a participant gets marked synthetic) admit simulated participants; pilot links (the only way a
    participant gets marked pilot) admit the researcher's pilot runs."""
    links = []
    for _ in range(count):
        code = new_link_code()
        session.add(
            EntryLink(study_id=study.id, code_sha256=digest(code), note=note, is_synthetic=synthetic, is_pilot=pilot)
        )
        # in the fragment: browsers never send it, so no server or proxy log, nor a Referer, holds the code
        links.append(LinkPublic(code=code, url=f"{base_url}/s/{study.slug}#code={code}"))
    session.commit()
    return LinksPublic(links=links)


def set_open(session: Session, study: Study, is_open: bool) -> None:
    study.is_open = is_open
    session.commit()


def _likert(session: Session, study: Study, protocol: Protocol) -> list[LikertSummaryPublic]:
    likert_ids = {item.id for item in protocol.block_survey.items if item.kind == "likert"}
    rows = session.execute(
        select(ConditionAssignment.condition_id, SurveyAnswer.item_id, SurveyAnswer.value_number)
        .join(
            SurveyAnswer,
            (SurveyAnswer.participant_id == ConditionAssignment.participant_id)
            & (SurveyAnswer.block_index == ConditionAssignment.block_index),
        )
        .join(Participant, Participant.id == ConditionAssignment.participant_id)
        .where(
            Participant.study_id == study.id,
            Participant.is_pilot.is_(False),
            SurveyAnswer.survey == SurveyKind.BLOCK,
        )
    ).all()
    values: dict[tuple[str, str], list[float]] = {}
    for condition_id, item_id, value in rows:
        if item_id in likert_ids and value is not None:
            values.setdefault((condition_id, item_id), []).append(value)
    summary = []
    for condition in protocol.conditions:
        for item in protocol.block_survey.items:
            sample = values.get((condition.id, item.id), [])
            if not sample:
                continue
            se = statistics.stdev(sample) / len(sample) ** 0.5 if len(sample) > 1 else None
            summary.append(
                LikertSummaryPublic(
                    condition_id=condition.id, item_id=item.id, n=len(sample), mean=statistics.fmean(sample), se=se
                )
            )
    return summary


def study_summary(session: Session, study: Study, protocol: Protocol, now: datetime) -> StudySummaryPublic:
    participants = _participants(session, study)
    counts = _status_counts(participants, protocol, now)
    finished = counts["completed"] + counts["dropped"]
    durations = [
        (p.completed_at - p.entered_at).total_seconds() / 60 for p in participants if p.completed_at is not None
    ]
    episodes = _episode_counts(session, study)
    queries = dict(
        session.execute(
            select(Episode.condition_id, func.count(Query.id))
            .join(Query, Query.episode_id == Episode.id)
            .join(Participant, Participant.id == Episode.participant_id)
            .where(Participant.study_id == study.id, Participant.is_pilot.is_(False), Episode.is_practice.is_(False))
            .group_by(Episode.condition_id)
        ).all()
    )
    return StudySummaryPublic(
        slug=study.slug,
        protocol_sha256=study.protocol_sha256,
        participants=counts,
        completion_rate=counts["completed"] / finished if finished else None,
        median_duration_min=statistics.median(durations) if durations else None,
        attention_check={
            "passed": sum(1 for p in participants if p.attention_check_passed is True),
            "failed": sum(1 for p in participants if p.attention_check_passed is False),
        },
        episodes={s.value: sum(c.get(s.value, 0) for c in episodes.values()) for s in EpisodeStatus},
        queries_per_condition={c.id: queries.get(c.id, 0) for c in protocol.conditions},
        likert=_likert(session, study, protocol),
    )
