"""A participant's way through the plan: consent, information pages and surveys, each stored exactly once.

Every submission names its page. The current page is stored and the participant moves on; a page
already passed accepts the very same submission again (a resent request after a lost response) and
refuses a different one; a page not yet reached is refused.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.server.db.models import ParticipantStatus, SurveyAnswer, SurveyKind
from backend.server.errors import ConflictError, NotFoundError
from backend.server.plan import PageKind, has_attention_check, survey_items
from backend.server.protocol import ATTENTION_CHECK_ITEM_ID
from backend.server.schemas import ConsentCreate, PageAckCreate, SurveyCreate
from backend.server.services.context import ParticipantContext
from backend.server.services.surveys import CheckedAnswer, check_answers


def give_consent(session: Session, ctx: ParticipantContext, body: ConsentCreate, now: datetime) -> None:
    """Agree (move on) or decline (the participant stops here, nothing else is collected)."""
    index, _ = ctx.page("consent")
    participant = ctx.participant
    if participant.status == ParticipantStatus.DECLINED:
        if body.agree:
            raise ConflictError("consent was declined; the study cannot be continued", code="consent_declined")
        return
    if index < participant.page_index:
        if not body.agree:
            raise ConflictError("consent was already given; to stop, close the window", code="already_answered")
        return
    if body.agree:
        ctx.advance(now)
    else:
        participant.status = ParticipantStatus.DECLINED
    session.commit()


def acknowledge_page(
    session: Session, ctx: ParticipantContext, page_id: str, body: PageAckCreate, now: datetime
) -> None:
    """Mark an instructions page as read."""
    index, page = ctx.page(page_id)
    if page.kind is not PageKind.INSTRUCTIONS:
        raise NotFoundError(f"page {page_id!r} is not an instructions page", code="page_not_found")
    ctx.require_open(index)
    if index == ctx.participant.page_index:
        ctx.advance(now)
        session.commit()


def _stored(session: Session, ctx: ParticipantContext, page_id: str) -> dict[str, float | str | None]:
    rows = session.scalars(
        select(SurveyAnswer).where(SurveyAnswer.participant_id == ctx.participant.id, SurveyAnswer.page_id == page_id)
    ).all()
    return {row.item_id: row.value_number if row.value_number is not None else row.value_text for row in rows}


def submit_survey(session: Session, ctx: ParticipantContext, page_id: str, body: SurveyCreate, now: datetime) -> None:
    """Store one survey page (one row per item) and move on, or accept an identical resend."""
    index, page = ctx.page(page_id)
    if page.kind is not PageKind.SURVEY or page.survey is None:
        raise NotFoundError(f"page {page_id!r} is not a survey page", code="page_not_found")
    ctx.require_open(index)
    items = survey_items(ctx.protocol, page)
    checked = check_answers(items, body.answers)
    if index < ctx.participant.page_index:
        if _stored(session, ctx, page_id) != {answer.item_id: answer.value for answer in checked}:
            raise ConflictError(f"page {page_id!r} was already answered differently", code="already_answered")
        return
    for answer in checked:
        session.add(_row(ctx, page_id, page.survey, page.block_index, answer, body.page_time_ms, now))
    if has_attention_check(ctx.protocol, page) and ctx.protocol.attention_check is not None:
        given = next((a.number for a in checked if a.item_id == ATTENTION_CHECK_ITEM_ID), None)
        ctx.participant.attention_check_passed = given == ctx.protocol.attention_check.expected
    ctx.advance(now)
    session.commit()


def _row(
    ctx: ParticipantContext,
    page_id: str,
    survey: SurveyKind,
    block_index: int | None,
    answer: CheckedAnswer,
    page_time_ms: float | None,
    now: datetime,
) -> SurveyAnswer:
    return SurveyAnswer(
        participant_id=ctx.participant.id,
        page_id=page_id,
        survey=survey,
        block_index=block_index,
        item_id=answer.item_id,
        item_kind=answer.item_kind,
        value_number=answer.number,
        value_text=answer.text,
        page_time_ms=page_time_ms,
        answered_at=now,
    )
