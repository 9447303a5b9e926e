"""Request and response models of the HTTP API, apart from the tables (``XCreate`` in, ``XPublic`` out).

Nothing in a participant-facing model can carry a condition's id, method or parameters: episodes and
block surveys are named by their block label only ("Car B").
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, StrictBool, StrictStr, model_validator

from backend.server.protocol import SurveyItem
from backend.server.text import CLEAN_TEXT, FiniteFloat, SafeInt


def _not_a_bool(value: object) -> object:
    if isinstance(value, bool):
        raise ValueError("a number is expected, not true or false")
    return value


NOT_A_BOOL = BeforeValidator(_not_a_bool)
"""For integers: JSON Schema's integers include 3.0 (so no strict mode), but true/false are not numbers."""

ExternalId = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,128}$")]
Code = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{8,64}$")]
PageId = Annotated[str, Field(pattern=r"^[a-z0-9-]{1,40}$")]
OpaqueId = Annotated[str, Field(pattern=r"^[0-9a-f]{24}$")]
ItemKey = Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]{0,39}$")]
PageTime = Annotated[
    float, Field(ge=0, le=7 * 24 * 3600 * 1000, strict=True, description="Time the page was open [ms].")
]
AnswerValue = SafeInt | FiniteFloat | Annotated[StrictStr, Field(max_length=5000), CLEAN_TEXT]
"""A survey answer: a number JSON represents exactly, or text (normalised: backend/server/text.py)."""


class RequestModel(BaseModel):
    """Requests refuse unknown fields, so a misspelt field is an error rather than silently ignored."""

    model_config = ConfigDict(extra="forbid")


# ---- participant side -------------------------------------------------------------------------------------


class EntryModesPublic(BaseModel):
    prolific: bool
    links: bool
    anonymous: bool


class StudyPublic(BaseModel):
    slug: str
    title: str
    is_open: bool
    entry: EntryModesPublic


class EntryCreate(RequestModel):
    """How a browser enters: Prolific's URL parameters, a one-time link code, or nothing (anonymous studies)."""

    prolific_pid: ExternalId | None = Field(None, description="PROLIFIC_PID of the study link.")
    study_id: ExternalId | None = Field(None, description="STUDY_ID of the study link.")
    session_id: ExternalId | None = Field(None, description="SESSION_ID of the study link.")
    link_code: Code | None = Field(None, description="Code of a one-time link.")
    resume_token: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,200}$")] | None = Field(
        None,
        description="The token this browser holds from an earlier entry: the proof that lets a re-entry (same "
        "link code or Prolific id) resume while the participant is active elsewhere.",
    )


class ConsentPagePublic(BaseModel):
    kind: Literal["consent"] = "consent"
    id: str
    title: str
    text: str
    agree_label: str
    decline_label: str


class ScreeningPagePublic(BaseModel):
    """The connection and device check: what the browser measures against, and the protocol's thresholds."""

    kind: Literal["screening"] = "screening"
    id: str
    title: str
    text: str
    min_throughput_mbit_s: float
    max_round_trip_ms: float
    min_viewport_width_px: int
    min_viewport_height_px: int
    allow_touch_only: bool
    download_bytes: int = Field(description="Size of the check's download (GET /participant/screening/download).")


class InstructionsPagePublic(BaseModel):
    kind: Literal["instructions"] = "instructions"
    id: str
    title: str
    text: str


class SurveyPagePublic(BaseModel):
    kind: Literal["survey"] = "survey"
    id: str
    title: str
    intro: str
    block_label: str | None = Field(description="The block rated ('Car B'); empty for the pre and final surveys.")
    items: list[SurveyItem]


class EpisodePagePublic(BaseModel):
    kind: Literal["episode"] = "episode"
    id: str
    title: str
    text: str
    block_label: str | None = Field(description="The block's label; empty for the practice drive.")
    is_practice: bool
    episode_id: str = Field(description="Opaque id of the episode (for its WebSocket).")
    episode_number: int = Field(description="1-based position within the block.")
    episodes_in_block: int
    duration_s: float = Field(description="Length of the drive [s].")
    countdown_s: float = Field(description="Countdown before the drive [s].")


class CompletePagePublic(BaseModel):
    kind: Literal["complete"] = "complete"
    id: str
    title: str
    message: str


PagePublic = Annotated[
    ConsentPagePublic
    | ScreeningPagePublic
    | InstructionsPagePublic
    | SurveyPagePublic
    | EpisodePagePublic
    | CompletePagePublic,
    Field(discriminator="kind"),
]


class CompletionPublic(BaseModel):
    message: str
    code: str | None
    redirect_url: str | None


class ScreenedOutPublic(BaseModel):
    """What a participant who failed the check sees, and (Prolific entries) where to go back to the platform."""

    title: str
    message: str
    failed: list[Literal["round_trip", "throughput", "viewport", "touch_only"]] = Field(
        description="Which requirements the check did not meet."
    )
    prolific: bool = Field(description="The participant came from Prolific (show the way back to it).")
    return_url: str | None = Field(description="Where a Prolific participant goes from here (the protocol's).")


class ParticipantStatePublic(BaseModel):
    participant_id: str = Field(description="Pseudonymous id (also in the exports).")
    study: StudyPublic
    status: Literal["active", "completed", "declined", "screened_out"]
    page_index: int = Field(description="Position of the current page in ``pages``.")
    current_page_id: str
    pages: list[PagePublic]
    completion: CompletionPublic | None = Field(description="Present once the last page is reached.")
    declined_message: str | None = Field(description="Present when consent was declined.")
    screened_out: ScreenedOutPublic | None = Field(
        None, description="Present when the connection and device check was not passed."
    )


class EntryPublic(BaseModel):
    token: str = Field(description="Bearer token for every participant request; keep it secret.")
    resumed: bool = Field(description="True when an existing participant came back.")
    state: ParticipantStatePublic


class ConsentCreate(RequestModel):
    agree: StrictBool
    page_time_ms: PageTime | None = None


class SurveyCreate(RequestModel):
    answers: dict[ItemKey, AnswerValue] = Field(
        max_length=100, description="Answer per item id.", json_schema_extra={"additionalProperties": False}
    )
    page_time_ms: PageTime | None = None


class ScreeningReportCreate(RequestModel):
    """What the browser measured against this server; the server compares it with the protocol's thresholds."""

    round_trip_ms: Annotated[float, Field(ge=0, le=600_000, strict=True)] = Field(
        description="Median round trip of the check's pings [ms]."
    )
    throughput_mbit_s: Annotated[float, Field(ge=0, le=1_000_000, strict=True)] = Field(
        description="Throughput of the check's download [Mbit/s]."
    )
    viewport_width_px: Annotated[int, Field(ge=1, le=100_000), NOT_A_BOOL] = Field(
        description="The browser's viewport width [CSS px]."
    )
    viewport_height_px: Annotated[int, Field(ge=1, le=100_000), NOT_A_BOOL] = Field(
        description="The browser's viewport height [CSS px]."
    )
    touch_only: StrictBool = Field(description="A touch screen and no fine pointer (mouse, trackpad).")
    page_time_ms: PageTime | None = None


class ScreeningPingPublic(BaseModel):
    pong: Literal[True] = True


class PageAckCreate(RequestModel):
    page_time_ms: PageTime | None = None


class EpisodePublic(BaseModel):
    episode_id: str
    page_id: str
    block_label: str | None
    is_practice: bool
    duration_s: float
    countdown_s: float
    status: Literal["pending", "running", "completed", "abandoned"]


ClientEventKind = Literal[
    "page_view", "focus", "blur", "hidden", "visible", "reconnect", "resize", "fullscreen_enter", "fullscreen_exit"
]
DetailValue = StrictBool | SafeInt | FiniteFloat | Annotated[StrictStr, Field(max_length=200), CLEAN_TEXT] | None
DetailKey = Annotated[str, Field(max_length=40), CLEAN_TEXT]


ClientTime = Annotated[float, Field(ge=0, le=1e14, strict=True, description="Client clock, Unix epoch [ms].")]


class ClientEventCreate(RequestModel):
    event_id: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$", description="Client's unique id of the event.")]
    kind: ClientEventKind
    page_id: PageId | None = None
    episode_id: OpaqueId | None = None
    client_time_ms: ClientTime | None = None
    detail: dict[DetailKey, DetailValue] | None = Field(None, max_length=20)


class ClientEventsCreate(RequestModel):
    events: list[ClientEventCreate] = Field(min_length=1, max_length=100)


class ClientEventsPublic(BaseModel):
    stored: int
    duplicates: int = Field(description="Events already stored under the same event_id (not stored again).")


class HealthPublic(BaseModel):
    status: Literal["ok"]
    database: str
    revision: str | None


# ---- researcher side --------------------------------------------------------------------------------------


class StudyAdminPublic(BaseModel):
    slug: str
    title: str
    protocol_sha256: str
    is_open: bool
    created_at: datetime
    participants: dict[str, int] = Field(
        description="Participants by status (dropped: inactive too long), pilots left out (see pilots)."
    )
    pilots: dict[str, int] = Field(description="Pilot participants (pilot links) by status, counted apart.")


class ConditionAdminPublic(BaseModel):
    id: str
    method: str
    parameters: dict[str, float]
    beta: float
    repeat_rule: str


class OrderProgressPublic(BaseModel):
    order_index: int
    conditions: list[str]
    completed: int
    active: int
    dropped: int
    declined: int
    screened_out: int = Field(description="Failed the connection and device check (the slot went to the next person).")


class ConditionProgressPublic(BaseModel):
    condition_id: str
    blocks_rated: int = Field(description="Participants who submitted this condition's block survey.")
    episodes: dict[str, int] = Field(description="Episodes of this condition by status.")


class StudyDetailPublic(StudyAdminPublic):
    protocol_text: str
    counterbalancing: str
    conditions: list[ConditionAdminPublic]
    orders: list[OrderProgressPublic]
    condition_progress: list[ConditionProgressPublic]
    live_participants: int = Field(description="Active participants seen in the last two minutes.")
    running_episodes: int


class StudyUpdate(RequestModel):
    is_open: StrictBool


class ParticipantAdminPublic(BaseModel):
    participant_id: str
    entry_kind: str
    external_id: str
    status: str
    order_index: int
    condition_order: list[str]
    page_index: int
    pages_total: int
    current_page_id: str
    entry_count: int
    attention_check_passed: bool | None
    is_synthetic: bool = Field(description="A simulated participant (interject bots), not a person.")
    is_pilot: bool = Field(
        description="A pilot participant (a pilot link): outside counterbalancing and, by default, the analysis."
    )
    screening_round_trip_ms: float | None = Field(None, description="Round trip the connection check measured [ms].")
    screening_throughput_mbit_s: float | None = Field(None, description="Throughput the check measured [Mbit/s].")
    screening_viewport: str | None = Field(None, description="Viewport at the check, 'width x height' [CSS px].")
    screening_touch_only: bool | None = Field(None, description="A touch-only device at the check.")
    screening_failed: str | None = Field(None, description="What the check failed (screened out), comma-separated.")
    entered_at: datetime
    last_seen_at: datetime
    completed_at: datetime | None


class LinkCreate(RequestModel):
    count: Annotated[int, Field(ge=1, le=500), NOT_A_BOOL] = 1
    note: Annotated[str, Field(max_length=200), CLEAN_TEXT] | None = None
    synthetic: StrictBool = Field(
        False,
        description="Links for simulated participants (interject bots): whoever enters is marked synthetic, and "
        "they work even where the protocol does not allow invitation links.",
    )
    pilot: StrictBool = Field(
        False,
        description="Pilot links (the researcher trying the study): whoever enters is marked pilot, is never "
        "counted in counterbalancing, is left out of `interject report` unless asked for, and may enter while the "
        "study is closed or its protocol allows no invitation links.",
    )

    @model_validator(mode="after")
    def _one_kind(self) -> LinkCreate:
        if self.synthetic and self.pilot:
            raise ValueError("a link is for a simulated participant or a pilot, not both")
        return self


class LinkPublic(BaseModel):
    code: str = Field(description="Shown only now: the server keeps only its hash.")
    url: str


class LinksPublic(BaseModel):
    links: list[LinkPublic]


class LikertSummaryPublic(BaseModel):
    condition_id: str
    item_id: str
    n: int
    mean: float
    se: float | None = Field(description="Standard error of the mean (empty for n < 2).")


class StudySummaryPublic(BaseModel):
    slug: str
    protocol_sha256: str
    participants: dict[str, int]
    completion_rate: float | None = Field(description="Completed / (completed + dropped); empty before any.")
    median_duration_min: float | None = Field(description="Median time from entry to completion [min].")
    attention_check: dict[str, int]
    episodes: dict[str, int]
    queries_per_condition: dict[str, int]
    likert: list[LikertSummaryPublic]


class ColumnDocPublic(BaseModel):
    name: str
    type: str
    description: str


class TableDocPublic(BaseModel):
    name: str
    description: str
    columns: list[ColumnDocPublic]


class DataDictionaryPublic(BaseModel):
    tables: list[TableDocPublic]
    formats: dict[str, str] = Field(description="How each export format encodes values (csv, parquet, text).")


class EpisodeAdminPublic(BaseModel):
    """One drive as the dashboard lists it (researchers only: it names the condition)."""

    episode_id: str = Field(description="The episode's public id (replay and watch name it).")
    participant_id: str
    is_pilot: bool
    is_synthetic: bool
    page_id: str
    condition_id: str
    method: str
    status: Literal["pending", "running", "completed", "abandoned"]
    started_at: datetime | None
    completed_at: datetime | None
    questions: int = Field(description="Queries asked so far.")
    answered: int = Field(description="Queries answered so far.")
    running_on: Literal["this_instance", "other_instance"] | None = Field(
        description="Where its lease is held now: this server instance (it can be watched live through it), "
        "another instance of a multi-instance deployment, or nowhere (not running now)."
    )


class ReplayOptionPublic(BaseModel):
    action: str = Field(description="Action name (lane_left, idle, lane_right, faster, slower).")
    label: str = Field(description="The option's text as the participant read it.")


class ReplayQueryPublic(BaseModel):
    """One query of a drive: both options as shown, what became of it, how long the participant took."""

    query_id: str
    step: int = Field(description="Decision step it was asked at (before that step's frames).")
    sub: int
    t_s: float = Field(description="Simulated time of the question [s].")
    left: ReplayOptionPublic
    right: ReplayOptionPublic
    status: Literal["open", "answered", "timed_out"]
    chosen_side: Literal["left", "right"] | None
    chosen_action: str | None
    response_time_ms: float | None = Field(description="From the previews being shown to the answer [ms].")


class ReplayStepPublic(BaseModel):
    step: int
    action: str
    label: str


class EpisodeTimelinePublic(BaseModel):
    """What the replay player shows under the picture (read from the database alone, no simulation)."""

    episode_id: str
    study_slug: str
    status: Literal["pending", "running", "completed", "abandoned"]
    frames_stored: int = Field(description="Live frames (ego rows) stored so far: 15 per executed step.")
    frame_rate_hz: float
    steps: list[ReplayStepPublic] = Field(description="Every executed decision step with its action, in order.")
    queries: list[ReplayQueryPublic]
