"""Entering a study: identify the person, resume them or create them with a counterbalanced order.

A re-entry with the same link code or Prolific id is a new sign-in to an existing session, so it follows
OWASP's session-management rules: the session gets a new token (the old one stops working: no fixation),
and only a browser that proves it holds the current token (``resume_token``) may take the session over
at once. Without that proof, the re-entry is refused while the participant is live (seen within
``session_takeover_after_s``, or driving an episode); after that it resumes (a person back on another
device), so whoever learns a code cannot push the participant out of a study they are taking. Simulated
participants (synthetic links) resume without proof: a bot run restarted from its saved codes has nobody
to protect. Pilot links (the researcher's pilot runs) enter even a closed study, or one whose protocol allows
no invitation links, and their participants never count in counterbalancing (:mod:`backend.server.assignment`).
"""

from __future__ import annotations

import secrets
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.server.assignment import assign_order, assign_scenario_row, condition_orders
from backend.server.db.models import (
    ConditionAssignment,
    EntryKind,
    EntryLink,
    Episode,
    EpisodeStatus,
    Participant,
    ParticipantStatus,
    Study,
)
from backend.server.errors import ConflictError, InvalidInputError, NotFoundError
from backend.server.plan import PageKind, build_plan
from backend.server.protocol import Condition, Protocol
from backend.server.schemas import EntryCreate
from backend.server.services.context import ParticipantContext, load_context
from backend.server.services.studies import ProtocolCache, get_study
from backend.server.tokens import digest, new_public_id, new_token


@dataclass(frozen=True)
class Identity:
    kind: EntryKind
    external_id: str
    link: EntryLink | None = None


class UnknownLinkError(NotFoundError):
    """A link code that admits nobody: a failed authentication (it counts against the client's budget)."""


def _identify(session: Session, study: Study, protocol: Protocol, request: EntryCreate) -> Identity:
    entry = protocol.entry
    if request.prolific_pid is not None and request.link_code is not None:
        raise InvalidInputError("give either PROLIFIC_PID or a link code, not both", code="ambiguous_entry")
    if request.prolific_pid is None and (request.study_id is not None or request.session_id is not None):
        raise InvalidInputError("STUDY_ID and SESSION_ID come with a PROLIFIC_PID", code="missing_prolific_pid")
    if request.prolific_pid is not None:
        if not entry.prolific:
            raise InvalidInputError("this study is not entered through Prolific links", code="entry_not_allowed")
        if entry.prolific_study_id is None:
            raise InvalidInputError(
                "this study's protocol names no Prolific study (entry.prolific_study_id), so Prolific links "
                "cannot be checked and are refused",
                code="prolific_study_not_set",
            )
        if request.study_id != entry.prolific_study_id:
            raise InvalidInputError("STUDY_ID does not match this study", code="wrong_prolific_study")
        return Identity(EntryKind.PROLIFIC, request.prolific_pid)
    if request.link_code is not None:
        link = session.scalars(
            select(EntryLink).where(EntryLink.study_id == study.id, EntryLink.code_sha256 == digest(request.link_code))
        ).one_or_none()
        if not entry.links and (link is None or not (link.is_synthetic or link.is_pilot)):  # the researcher's
            raise InvalidInputError("this study is not entered through invitation links", code="entry_not_allowed")
        if link is None:
            raise UnknownLinkError("this invitation link is not valid for this study", code="unknown_link")
        return Identity(EntryKind.LINK, f"link-{link.id}", link)
    if not entry.anonymous:
        raise InvalidInputError(
            "this study is entered through a Prolific link or an invitation link", code="entry_id_required"
        )
    return Identity(EntryKind.ANONYMOUS, f"anon-{secrets.token_hex(12)}")


def holds_session(participant: Participant, resume_token: str | None) -> bool:
    """Whether ``resume_token`` is the participant's current token (constant-time comparison of digests)."""
    if resume_token is None:
        return False
    return secrets.compare_digest(digest(resume_token), participant.token_sha256)


def is_live(session: Session, participant: Participant, now: datetime, window_s: float) -> bool:
    """Whether the participant's browser was active within ``window_s`` or one of their drives holds a lease."""
    if now - participant.last_seen_at < timedelta(seconds=window_s):
        return True
    leased = session.scalars(
        select(Episode.id).where(Episode.participant_id == participant.id, Episode.lease_expires_at > now).limit(1)
    ).first()
    return leased is not None


def _resume(
    session: Session, participant: Participant, request: EntryCreate, token: str, now: datetime, takeover_s: float
) -> None:
    if participant.status == ParticipantStatus.COMPLETED:
        raise ConflictError(
            "this id has already completed the study; it cannot be taken again", code="already_completed"
        )
    if participant.status == ParticipantStatus.DECLINED:
        raise ConflictError("consent was declined with this id; the study cannot be taken", code="consent_declined")
    proven = participant.is_synthetic or holds_session(participant, request.resume_token)  # bots: nobody to protect
    if not proven and is_live(session, participant, now, takeover_s):
        minutes = max(1, round(takeover_s / 60))
        raise ConflictError(
            "this study is open in another window or browser: please continue there. If you closed it, you can "
            f"continue here about {minutes} minute(s) after your last action there.",
            code="session_active",
        )
    participant.token_sha256 = digest(token)  # the new token replaces the old one: one browser at a time
    if participant.status != ParticipantStatus.SCREENED_OUT:  # screened out stays so: they see that page again
        participant.status = ParticipantStatus.ACTIVE
    participant.entry_count += 1
    participant.last_seen_at = now
    if request.session_id is not None:
        participant.prolific_session_id = request.session_id


def _episode(participant: Participant, page_id: str, condition: Condition, **fields: object) -> Episode:
    return Episode(
        public_id=new_public_id(),
        participant_id=participant.id,
        page_id=page_id,
        condition_id=condition.id,
        method=condition.method,
        parameters=condition.parameters,
        beta=condition.beta,
        repeat_rule=condition.repeat_rule.value,
        status=EpisodeStatus.PENDING,
        attempts=0,
        **fields,
    )


def _scenario_key(session: Session, study: Study, protocol: Protocol) -> int:
    """The new participant's key of the scenario order (:mod:`backend.envs.scenarios`): the least-taken row of
    a Latin square, the entry number in the study for shuffled orders (its shuffles' seed), 0 for fixed."""
    order = protocol.episodes.order
    if order == "latin_square":
        return assign_scenario_row(session, study.id, protocol.scenario_design_rows())
    if order == "shuffled":  # pilots do not count: a pilot run leaves the study's shuffles as they were
        entered = (
            select(func.count())
            .select_from(Participant)
            .where(Participant.study_id == study.id, Participant.is_pilot.is_(False))
        )
        return int(session.scalar(entered) or 0)
    return 0


def _create(
    session: Session,
    study: Study,
    protocol: Protocol,
    identity: Identity,
    request: EntryCreate,
    token: str,
    now: datetime,
) -> Participant:
    orders = condition_orders(len(protocol.conditions), protocol.counterbalancing.scheme)
    order_index = assign_order(session, study.id, len(orders), protocol.counterbalancing.release_inactive_after_s, now)
    order = list(orders[order_index])
    scenario_key = _scenario_key(session, study, protocol)
    participant = Participant(
        public_id=new_public_id(),
        study_id=study.id,
        entry_kind=identity.kind,
        external_id=identity.external_id,
        prolific_study_id=request.study_id,
        prolific_session_id=request.session_id,
        token_sha256=digest(token),
        status=ParticipantStatus.ACTIVE,
        order_index=order_index,
        scenario_order_index=scenario_key,
        page_index=0,
        entry_count=1,
        entered_at=now,
        last_seen_at=now,
        is_synthetic=identity.link is not None and identity.link.is_synthetic,
        is_pilot=identity.link is not None and identity.link.is_pilot,
    )
    session.add(participant)
    session.flush()
    for block_index, condition_index in enumerate(order):
        condition = protocol.conditions[condition_index]
        session.add(
            ConditionAssignment(
                participant_id=participant.id,
                block_index=block_index,
                block_label=protocol.label_for_block(block_index),
                condition_id=condition.id,
                method=condition.method,
                parameters=condition.parameters,
                beta=condition.beta,
                repeat_rule=condition.repeat_rule.value,
            )
        )
    for page in build_plan(protocol, order):
        if page.kind is not PageKind.EPISODE:
            continue
        if page.is_practice and protocol.practice is not None:
            practice = protocol.practice
            session.add(
                _episode(
                    participant,
                    page.id,
                    practice.condition,
                    is_practice=True,
                    block_index=None,
                    episode_index=0,
                    scenario_index=0,
                    seed=practice.seed,
                    duration_s=practice.duration_s,
                )
            )
        elif page.condition_index is not None and page.episode_index is not None:
            scenario = protocol.scenario_order_for(page.condition_index, scenario_key)[page.episode_index]
            session.add(
                _episode(
                    participant,
                    page.id,
                    protocol.conditions[page.condition_index],
                    is_practice=False,
                    block_index=page.block_index,
                    episode_index=page.episode_index,
                    scenario_index=scenario,
                    seed=protocol.seeds_for(page.condition_index)[scenario],
                    duration_s=protocol.episodes.duration_s,
                )
            )
    if identity.link is not None:
        identity.link.participant_id = participant.id
        identity.link.used_at = now
    return participant


AdmitNew = Callable[[Identity], None]
"""Called before a new participant is created (the per-address entry budget); raises to refuse."""


def enter_study(
    session: Session,
    cache: ProtocolCache,
    slug: str,
    request: EntryCreate,
    now: datetime,
    *,
    takeover_s: float,
    admit_new: AdmitNew | None = None,
) -> tuple[ParticipantContext, str, bool]:
    """Resume or create the participant; return their context, their new token and whether they resumed.

    The study row is locked first (PostgreSQL; on SQLite the write transaction already is), so concurrent
    entries see each other: one record per external id, and balanced orders. ``takeover_s`` is how long a
    participant counts as live for a re-entry without their token (see the module docstring).
    """
    study = get_study(session, slug, lock=True)
    protocol = cache.protocol_of(study)
    identity = _identify(session, study, protocol, request)
    participant = session.scalars(
        select(Participant)
        .where(
            Participant.study_id == study.id,
            Participant.entry_kind == identity.kind,
            Participant.external_id == identity.external_id,
        )
        .with_for_update()
    ).one_or_none()
    token = new_token()
    if participant is not None:
        _resume(session, participant, request, token, now, takeover_s)
        resumed = True
    else:
        if not study.is_open and (identity.link is None or not identity.link.is_pilot):  # pilots come before
            raise ConflictError("this study is closed to new participants", code="study_closed")
        if admit_new is not None:
            admit_new(identity)
        participant = _create(session, study, protocol, identity, request, token, now)
        resumed = False
    session.commit()
    return load_context(session, participant, cache), token, resumed
