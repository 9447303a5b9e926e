"""Participant API: entering a study and going through its pages. Every route acts on the token's participant."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response

from backend.server.deps import ClientDep, NowDep, ParticipantDep, ParticipantIdDep, SessionDep, StateDep
from backend.server.errors import ERROR_RESPONSES
from backend.server.schemas import (
    ClientEventsCreate,
    ClientEventsPublic,
    ConsentCreate,
    EntryCreate,
    EntryPublic,
    EpisodePublic,
    PageAckCreate,
    ParticipantStatePublic,
    ScreeningPingPublic,
    ScreeningReportCreate,
    StudyPublic,
    SurveyCreate,
)
from backend.server.services import entry, events, progress, screening, views
from backend.server.services.episodes import participant_episode
from backend.server.services.studies import get_study

router = APIRouter(prefix="/api/v1", tags=["participant"], responses=ERROR_RESPONSES)

SlugPath = Annotated[str, Path(pattern=r"^[a-z0-9][a-z0-9-]{0,62}$", description="The study's URL name.")]
PagePath = Annotated[str, Path(pattern=r"^[a-z0-9-]{1,40}$", description="A page id of the plan.")]
EpisodePath = Annotated[str, Path(pattern=r"^[0-9a-f]{24}$", description="An episode's opaque id.")]


@router.get("/studies/{slug}", response_model=StudyPublic)
def get_public_study(slug: SlugPath, session: SessionDep, state: StateDep) -> StudyPublic:
    """What the landing page needs: the study's title and how it is entered."""
    study = get_study(session, slug)
    return views.study_public(study, state.protocols.protocol_of(study))


@router.post("/studies/{slug}/entries", response_model=EntryPublic)
def enter_study(
    slug: SlugPath, body: EntryCreate, session: SessionDep, state: StateDep, now: NowDep, client: ClientDep
) -> EntryPublic:
    """Enter (or come back to) a study; returns a fresh token and the whole plan.

    Coming back while the study is open in another browser needs that browser's token (``resume_token``).
    """
    limits = state.limits
    if body.link_code is not None:
        limits.check_authentication(client)

    def admit_new(identity: entry.Identity) -> None:
        if identity.link is None or not identity.link.is_synthetic:  # the researcher's bots share one address
            limits.spend_entry(client)

    try:
        ctx, token, resumed = entry.enter_study(
            session,
            state.protocols,
            slug,
            body,
            now,
            takeover_s=state.settings.session_takeover_after_s,
            admit_new=admit_new,
        )
    except entry.UnknownLinkError:
        limits.record_failed_authentication(client)
        raise
    return EntryPublic(token=token, resumed=resumed, state=views.participant_state(session, ctx))


@router.get("/participant/state", response_model=ParticipantStatePublic)
def get_participant_state(ctx: ParticipantDep, session: SessionDep) -> ParticipantStatePublic:
    """The plan and the current page (for resuming after a reload)."""
    return views.participant_state(session, ctx)


@router.post("/participant/consent", response_model=ParticipantStatePublic)
def give_consent(body: ConsentCreate, ctx: ParticipantDep, session: SessionDep, now: NowDep) -> ParticipantStatePublic:
    """Agree to take part, or decline (which ends the study for this participant)."""
    progress.give_consent(session, ctx, body, now)
    return views.participant_state(session, ctx)


@router.get("/participant/screening/ping", response_model=ScreeningPingPublic)
def ping_screening(participant_id: ParticipantIdDep, state: StateDep) -> ScreeningPingPublic:
    """The connection check's round trip: as small an answer as the API gives (counted against its budget)."""
    state.limits.spend_screening(participant_id)
    return ScreeningPingPublic()


@router.get(
    "/participant/screening/download",
    response_class=Response,
    responses={200: {"content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}}}},
)
def download_screening(participant_id: ParticipantIdDep, state: StateDep) -> Response:
    """The connection check's throughput: a fixed block of incompressible bytes (counted against its budget)."""
    state.limits.spend_screening(participant_id)
    return Response(screening.DOWNLOAD_PAYLOAD, media_type="application/octet-stream")


@router.post("/participant/screening", response_model=ParticipantStatePublic)
def report_screening(
    body: ScreeningReportCreate, ctx: ParticipantDep, session: SessionDep, now: NowDep
) -> ParticipantStatePublic:
    """Report the connection check's figures: passing moves on; failing screens the participant out for good."""
    screening.submit_report(ctx, body, now)
    session.commit()
    return views.participant_state(session, ctx)


@router.post("/participant/pages/{page_id}/ack", response_model=ParticipantStatePublic)
def acknowledge_page(
    page_id: PagePath, body: PageAckCreate, ctx: ParticipantDep, session: SessionDep, now: NowDep
) -> ParticipantStatePublic:
    """Mark an instructions page as read."""
    progress.acknowledge_page(session, ctx, page_id, body, now)
    return views.participant_state(session, ctx)


@router.post("/participant/surveys/{page_id}", response_model=ParticipantStatePublic)
def submit_survey(
    page_id: PagePath, body: SurveyCreate, ctx: ParticipantDep, session: SessionDep, now: NowDep
) -> ParticipantStatePublic:
    """Submit a survey page; stored once, an identical resend is accepted, a different one refused."""
    progress.submit_survey(session, ctx, page_id, body, now)
    return views.participant_state(session, ctx)


@router.get("/participant/episodes/{episode_id}", response_model=EpisodePublic)
def get_episode(episode_id: EpisodePath, ctx: ParticipantDep, session: SessionDep) -> EpisodePublic:
    """One of this participant's episodes."""
    return views.episode_public(ctx, participant_episode(session, ctx, episode_id))


@router.post("/participant/events", response_model=ClientEventsPublic)
def record_client_events(
    body: ClientEventsCreate, ctx: ParticipantDep, session: SessionDep, state: StateDep, now: NowDep
) -> ClientEventsPublic:
    """Store focus, visibility and reconnect events (each event_id once), within the participant's budgets."""
    return events.record_events(session, ctx, body, now, state.limits, state.settings.max_events_per_participant)
