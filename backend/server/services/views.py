"""What a participant sees of their plan: pages with block labels, never conditions, methods or parameters."""

from __future__ import annotations

from sqlalchemy.orm import Session

from backend.server.db.models import Episode, ParticipantStatus, Study
from backend.server.plan import Page, PageKind, survey_items, survey_of
from backend.server.protocol import Protocol
from backend.server.schemas import (
    CompletePagePublic,
    CompletionPublic,
    ConsentPagePublic,
    EntryModesPublic,
    EpisodePagePublic,
    EpisodePublic,
    InstructionsPagePublic,
    PagePublic,
    ParticipantStatePublic,
    ScreeningPagePublic,
    StudyPublic,
    SurveyPagePublic,
)
from backend.server.services.context import ParticipantContext
from backend.server.services.episodes import episodes_by_page
from backend.server.services.screening import DOWNLOAD_BYTES, screened_out_public


def study_public(study: Study, protocol: Protocol) -> StudyPublic:
    entry = protocol.entry
    return StudyPublic(
        slug=study.slug,
        title=protocol.title,
        is_open=study.is_open,
        entry=EntryModesPublic(prolific=entry.prolific, links=entry.links, anonymous=entry.anonymous),
    )


def _page_public(ctx: ParticipantContext, page: Page, episodes: dict[str, Episode]) -> PagePublic:
    protocol = ctx.protocol
    label = protocol.label_for_block(page.block_index) if page.block_index is not None else None
    if page.kind is PageKind.CONSENT:
        consent = protocol.consent
        return ConsentPagePublic(
            id=page.id,
            title=consent.title,
            text=consent.text,
            agree_label=consent.agree_label,
            decline_label=consent.decline_label,
        )
    if page.kind is PageKind.SCREENING and protocol.screening is not None:
        screening = protocol.screening
        return ScreeningPagePublic(
            id=page.id,
            title=screening.title,
            text=screening.text,
            min_throughput_mbit_s=screening.min_throughput_mbit_s,
            max_round_trip_ms=screening.max_round_trip_ms,
            min_viewport_width_px=screening.min_viewport_width_px,
            min_viewport_height_px=screening.min_viewport_height_px,
            allow_touch_only=screening.allow_touch_only,
            download_bytes=DOWNLOAD_BYTES,
        )
    if page.kind is PageKind.INSTRUCTIONS and page.instructions_index is not None:
        info = protocol.instructions[page.instructions_index]
        return InstructionsPagePublic(id=page.id, title=info.title, text=info.text)
    if page.kind is PageKind.SURVEY:
        survey = survey_of(protocol, page)
        title = f"{survey.title}: {label}" if label else survey.title
        return SurveyPagePublic(
            id=page.id, title=title, intro=survey.intro, block_label=label, items=survey_items(protocol, page)
        )
    if page.kind is PageKind.EPISODE:
        episode = episodes[page.id]
        practice = protocol.practice if page.is_practice else None
        number = (page.episode_index or 0) + 1
        per_block = 1 if page.is_practice else protocol.episodes.per_condition
        return EpisodePagePublic(
            id=page.id,
            title=practice.title if practice else f"{label}: drive {number} of {per_block}",
            text=practice.text if practice else "",
            block_label=label,
            is_practice=page.is_practice,
            episode_id=episode.public_id,
            episode_number=number,
            episodes_in_block=per_block,
            duration_s=episode.duration_s,
            countdown_s=protocol.episodes.countdown_s,
        )
    return CompletePagePublic(id=page.id, title="Done", message=protocol.completion.message)


def participant_state(session: Session, ctx: ParticipantContext) -> ParticipantStatePublic:
    """The participant's whole plan and where they are in it."""
    episodes = episodes_by_page(session, ctx.participant.id)
    participant = ctx.participant
    completed = participant.status == ParticipantStatus.COMPLETED
    declined = participant.status == ParticipantStatus.DECLINED
    screened_out = screened_out_public(ctx)
    completion = ctx.protocol.completion
    return ParticipantStatePublic(
        participant_id=participant.public_id,
        study=study_public(ctx.study, ctx.protocol),
        status="completed"
        if completed
        else "declined"
        if declined
        else "screened_out"
        if screened_out is not None
        else "active",
        page_index=participant.page_index,
        current_page_id=ctx.current_page.id,
        pages=[_page_public(ctx, page, episodes) for page in ctx.plan],
        completion=CompletionPublic(
            message=completion.message,
            code=completion.code,
            redirect_url=str(completion.redirect_url) if completion.redirect_url else None,
        )
        if completed
        else None,
        declined_message=ctx.protocol.consent.declined_message if declined else None,
        screened_out=screened_out,
    )


def episode_public(ctx: ParticipantContext, episode: Episode) -> EpisodePublic:
    """One episode as its participant sees it."""
    label = ctx.protocol.label_for_block(episode.block_index) if episode.block_index is not None else None
    return EpisodePublic(
        episode_id=episode.public_id,
        page_id=episode.page_id,
        block_label=label,
        is_practice=episode.is_practice,
        duration_s=episode.duration_s,
        countdown_s=ctx.protocol.episodes.countdown_s,
        status=episode.status.value,
    )
