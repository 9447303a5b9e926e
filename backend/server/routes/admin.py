"""Researcher API: every route needs the admin token (``Authorization: Bearer <admin token>``)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Query
from fastapi.responses import Response

from backend.server.deps import AdminDep, NowDep, SessionDep, StateDep
from backend.server.episodes.replay import load_episode
from backend.server.episodes.replays import MEDIA_TYPE as FRAMES_MEDIA_TYPE
from backend.server.episodes.replays import frame_messages, pack_frames
from backend.server.errors import ERROR_RESPONSES
from backend.server.export import (
    MEDIA_TYPES,
    ExportFormat,
    ExportTableName,
    data_dictionary,
    export_bundle,
    export_table,
)
from backend.server.schemas import (
    DataDictionaryPublic,
    EpisodeAdminPublic,
    EpisodeTimelinePublic,
    LinkCreate,
    LinksPublic,
    ParticipantAdminPublic,
    StudyAdminPublic,
    StudyDetailPublic,
    StudySummaryPublic,
    StudyUpdate,
)
from backend.server.services import admin, drives
from backend.server.services.studies import get_study

router = APIRouter(prefix="/api/v1/admin", tags=["admin"], dependencies=[AdminDep], responses=ERROR_RESPONSES)

SlugPath = Annotated[str, Path(pattern=r"^[a-z0-9][a-z0-9-]{0,62}$", description="The study's URL name.")]
EpisodePath = Annotated[
    str, Path(pattern=r"^[0-9a-f]{1,32}$", description="The episode's public id (or its row id in the exports).")
]
FILE_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"content": {media: {"schema": {"type": "string", "format": "binary"}} for media in MEDIA_TYPES.values()}}
}


@router.get("/studies", response_model=list[StudyAdminPublic])
def list_studies(session: SessionDep, state: StateDep, now: NowDep) -> list[StudyAdminPublic]:
    """Every stored study with its participants by status."""
    return admin.list_studies(session, state.protocols, now)


@router.get("/studies/{slug}", response_model=StudyDetailPublic)
def get_study_detail(slug: SlugPath, session: SessionDep, state: StateDep, now: NowDep) -> StudyDetailPublic:
    """Conditions, balance of the condition orders, progress per condition, live sessions."""
    study = get_study(session, slug)
    return admin.study_detail(session, study, state.protocols.protocol_of(study), now)


@router.patch("/studies/{slug}", response_model=StudyAdminPublic)
def update_study(
    slug: SlugPath, body: StudyUpdate, session: SessionDep, state: StateDep, now: NowDep
) -> StudyAdminPublic:
    """Open or close the study to new participants (those inside can still finish)."""
    study = get_study(session, slug, lock=True)
    admin.set_open(session, study, body.is_open)
    return admin.study_admin(session, study, state.protocols.protocol_of(study), now)


@router.get("/studies/{slug}/participants", response_model=list[ParticipantAdminPublic])
def list_participants(
    slug: SlugPath, session: SessionDep, state: StateDep, now: NowDep
) -> list[ParticipantAdminPublic]:
    """Every participant with status (drop-outs included), condition order and progress."""
    study = get_study(session, slug)
    return admin.list_participants(session, study, state.protocols.protocol_of(study), now)


@router.post("/studies/{slug}/links", response_model=LinksPublic, status_code=201)
def create_links(slug: SlugPath, body: LinkCreate, session: SessionDep, state: StateDep) -> LinksPublic:
    """Generate one-time links; each admits one participant (who may come back with it). Pilot links admit
    pilot participants, counted apart from the study's."""
    study = get_study(session, slug)
    return admin.create_links(
        session, study, body.count, body.note, state.settings.base_url, body.synthetic, body.pilot
    )


@router.get("/studies/{slug}/summary", response_model=StudySummaryPublic)
def get_study_summary(slug: SlugPath, session: SessionDep, state: StateDep, now: NowDep) -> StudySummaryPublic:
    """Completion, attention checks, episodes, queries per condition and Likert means with standard errors."""
    study = get_study(session, slug)
    return admin.study_summary(session, study, state.protocols.protocol_of(study), now)


@router.get("/data-dictionary", response_model=DataDictionaryPublic)
def get_data_dictionary() -> DataDictionaryPublic:
    """Every exported table and column with type and description (units in brackets)."""
    return data_dictionary()


@router.get("/studies/{slug}/export/{table}", response_class=Response, responses=FILE_RESPONSES)
def export_study_table(
    slug: SlugPath,
    table: ExportTableName,
    session: SessionDep,
    fmt: Annotated[ExportFormat, Query(alias="format")] = ExportFormat.CSV,
) -> Response:
    """One table of the study as CSV or Parquet; every row stamped with the protocol's sha256."""
    study = get_study(session, slug)
    content = export_table(session, study, table.value, fmt)
    filename = f"{study.slug}-{table.value}.{fmt.value}"
    return Response(
        content, media_type=MEDIA_TYPES[fmt], headers={"Content-Disposition": f'attachment; filename="{filename}"'}
    )


@router.get(
    "/studies/{slug}/export.zip",
    response_class=Response,
    responses={200: {"content": {"application/zip": {"schema": {"type": "string", "format": "binary"}}}}},
)
def export_study_bundle(slug: SlugPath, session: SessionDep, now: NowDep) -> Response:
    """Every table as CSV and Parquet, the data dictionary and the protocol, in one zip."""
    study = get_study(session, slug)
    filename = f"{study.slug}-export.zip"
    return Response(
        export_bundle(session, study, now),
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


@router.get("/studies/{slug}/episodes", response_model=list[EpisodeAdminPublic])
def list_episodes(slug: SlugPath, session: SessionDep, state: StateDep) -> list[EpisodeAdminPublic]:
    """Every started drive with its condition, questions, answers and where it runs now (for replay and watch)."""
    study = get_study(session, slug)
    return drives.list_episodes(session, study, state.episodes.owner)


@router.get("/studies/{slug}/episodes/{episode_id}/timeline", response_model=EpisodeTimelinePublic)
def get_episode_timeline(slug: SlugPath, episode_id: EpisodePath, state: StateDep) -> EpisodeTimelinePublic:
    """A stored drive's executed steps and queries (both options, the answer, the response time), from the
    database alone: what the replay player lays out under the picture."""
    return drives.timeline(load_episode(state.db, slug, episode_id, state.settings.fast_road))


@router.get(
    "/studies/{slug}/episodes/{episode_id}/replay",
    response_class=Response,
    responses={200: {"content": {FRAMES_MEDIA_TYPE: {"schema": {"type": "string", "format": "binary"}}}}},
)
async def replay_episode_frames(slug: SlugPath, episode_id: EpisodePath, state: StateDep) -> Response:
    """Re-simulate a stored drive exactly (from its seed and stored decisions, checked against its stored
    ego rows) and return its pictures: each one a u32 big-endian length, then the very binary message the
    participant's stream sent (the still, then every live frame). 429 while too many replays run."""
    replay = await state.episodes.replays.replay(state.db, slug, episode_id)
    body = pack_frames(frame_messages(replay))
    return Response(body, media_type=FRAMES_MEDIA_TYPE, headers={"Cache-Control": "no-store"})
