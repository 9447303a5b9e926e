"""A participant with everything their requests need: study, parsed protocol, condition order and plan."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.server.db.models import ConditionAssignment, Participant, ParticipantStatus, Study
from backend.server.errors import ConflictError, NotFoundError
from backend.server.plan import Page, PageKind, build_plan
from backend.server.protocol import Protocol
from backend.server.services.studies import ProtocolCache


@dataclass
class ParticipantContext:
    participant: Participant
    study: Study
    protocol: Protocol
    order: list[int]
    plan: list[Page]

    @property
    def current_page(self) -> Page:
        return self.plan[min(self.participant.page_index, len(self.plan) - 1)]

    def page(self, page_id: str) -> tuple[int, Page]:
        """Position and page called ``page_id`` in this participant's plan."""
        for index, page in enumerate(self.plan):
            if page.id == page_id:
                return index, page
        raise NotFoundError(f"there is no page {page_id!r} in your plan", code="page_not_found")

    def require_open(self, index: int) -> None:
        """Refuse work on a page that is not open yet, or by a participant who cannot go on."""
        status = self.participant.status
        if status == ParticipantStatus.DECLINED:
            raise ConflictError("consent was declined; the study cannot be continued", code="consent_declined")
        if status == ParticipantStatus.SCREENED_OUT:
            raise ConflictError(
                "the connection and device check was not passed; the study cannot be continued", code="screened_out"
            )
        if index > self.participant.page_index:
            raise ConflictError(
                f"page {self.plan[index].id!r} is not open yet; the current page is {self.current_page.id!r}",
                code="page_not_current",
            )

    def advance(self, now: datetime) -> None:
        """Move to the next page; reaching the completion page completes the study."""
        participant = self.participant
        participant.page_index = min(participant.page_index + 1, len(self.plan) - 1)
        if self.plan[participant.page_index].kind is PageKind.COMPLETE and participant.completed_at is None:
            participant.status = ParticipantStatus.COMPLETED
            participant.completed_at = now


def condition_order(session: Session, participant: Participant, protocol: Protocol) -> list[int]:
    """The participant's blocks as 0-based condition indices of the protocol."""
    index_of = {condition.id: index for index, condition in enumerate(protocol.conditions)}
    rows = session.scalars(
        select(ConditionAssignment)
        .where(ConditionAssignment.participant_id == participant.id)
        .order_by(ConditionAssignment.block_index)
    ).all()
    return [index_of[row.condition_id] for row in rows]


def load_context(session: Session, participant: Participant, cache: ProtocolCache) -> ParticipantContext:
    """Everything a participant's request needs, from their row."""
    study = session.get_one(Study, participant.study_id)
    protocol = cache.protocol_of(study)
    order = condition_order(session, participant, protocol)
    return ParticipantContext(participant, study, protocol, order, build_plan(protocol, order))
