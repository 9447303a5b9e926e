"""The study database: tidy, long tables with units in column names and a comment on every column.

The comments are the data dictionary of the exports (:mod:`backend.server.export`). Rows that hold
secrets keep only their hash (``token_sha256``, ``code_sha256``). Tables written during episodes
(``ego_frames``, ``step_features``, ``decisions``, ``queries``) are filled by the episode workers; the rest
by the participant and admin APIs.
"""

from __future__ import annotations

import enum
from datetime import datetime
from typing import Any

from sqlalchemy import JSON, Boolean, Enum, Float, ForeignKey, Integer, String, Text, UniqueConstraint, false
from sqlalchemy.orm import Mapped, mapped_column, relationship

from backend.server.db.base import Base, UTCDateTime, utcnow


def _enum(kind: type[enum.Enum], name: str) -> Enum:
    """A portable string enum column (no native type, so migrations stay the same on SQLite and PostgreSQL)."""
    return Enum(
        kind,
        name=name,
        native_enum=False,
        create_constraint=False,
        length=20,
        values_callable=lambda members: [member.value for member in members],
    )


class EntryKind(enum.StrEnum):
    PROLIFIC = "prolific"
    LINK = "link"
    ANONYMOUS = "anonymous"


class ParticipantStatus(enum.StrEnum):
    ACTIVE = "active"
    COMPLETED = "completed"
    DECLINED = "declined"
    DROPPED = "dropped"
    SCREENED_OUT = "screened_out"


class SurveyKind(enum.StrEnum):
    PRE = "pre"
    BLOCK = "block"
    FINAL = "final"


class EpisodeStatus(enum.StrEnum):
    PENDING = "pending"
    RUNNING = "running"
    COMPLETED = "completed"
    ABANDONED = "abandoned"


class DecisionKind(enum.StrEnum):
    ACT = "act"
    QUERY = "query"


class QueryStatus(enum.StrEnum):
    OPEN = "open"
    ANSWERED = "answered"
    TIMED_OUT = "timed_out"


class LeaseEventKind(enum.StrEnum):
    CLAIM = "claim"
    RENEW = "renew"
    RELEASE = "release"


class ScreenSide(enum.StrEnum):
    LEFT = "left"
    RIGHT = "right"


class Study(Base):
    __tablename__ = "studies"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, comment="Row id of the study.")
    slug: Mapped[str] = mapped_column(String(63), unique=True, comment="URL name of the study (/s/<slug>).")
    title: Mapped[str] = mapped_column(String(300), comment="Title from the protocol.")
    protocol_text: Mapped[str] = mapped_column(Text, comment="Exact YAML text of the protocol.")
    protocol_sha256: Mapped[str] = mapped_column(String(64), comment="Hex sha256 of protocol_text (UTF-8).")
    is_open: Mapped[bool] = mapped_column(Boolean, default=True, comment="Whether new participants may enter.")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, comment="When registered [UTC].")

    participants: Mapped[list[Participant]] = relationship(back_populates="study")


class Participant(Base):
    __tablename__ = "participants"
    __table_args__ = (UniqueConstraint("study_id", "entry_kind", "external_id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, comment="Row id of the participant.")
    public_id: Mapped[str] = mapped_column(String(32), unique=True, comment="Pseudonymous id used in exports.")
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id"), index=True, comment="Study entered.")
    entry_kind: Mapped[EntryKind] = mapped_column(
        _enum(EntryKind, "entry_kind"), comment="How they entered: prolific, link (one-time code) or anonymous."
    )
    external_id: Mapped[str] = mapped_column(
        String(128), comment="PROLIFIC_PID, the link's row id, or a generated id; one record per external id."
    )
    prolific_study_id: Mapped[str | None] = mapped_column(String(128), comment="STUDY_ID of the study link.")
    prolific_session_id: Mapped[str | None] = mapped_column(String(128), comment="SESSION_ID of the latest entry.")
    token_sha256: Mapped[str] = mapped_column(
        String(64), unique=True, comment="sha256 of the participant's current bearer token (the token is not kept)."
    )
    status: Mapped[ParticipantStatus] = mapped_column(
        _enum(ParticipantStatus, "participant_status"),
        comment="active, completed, declined, dropped or screened_out (failed the connection and device check).",
    )
    order_index: Mapped[int] = mapped_column(Integer, comment="Row of the counterbalancing design (0-based).")
    scenario_order_index: Mapped[int] = mapped_column(
        Integer,
        default=0,
        server_default="0",
        comment=(
            "The participant's key of the scenario order (episodes.order): latin_square: their row of the design;"
            " shuffled: their entry number in the study, which seeds the shuffles; fixed: 0 (and before revision 0007)."
        ),
    )
    page_index: Mapped[int] = mapped_column(Integer, default=0, comment="Position of the current page in the plan.")
    attention_check_passed: Mapped[bool | None] = mapped_column(
        Boolean, comment="Answer to the attention check was the expected one (empty until answered)."
    )
    entry_count: Mapped[int] = mapped_column(Integer, default=1, comment="Entries so far (1 + resumptions).")
    entered_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, comment="First entry [UTC].")
    last_seen_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, comment="Last request [UTC].")
    completed_at: Mapped[datetime | None] = mapped_column(UTCDateTime, comment="When the last page was reached [UTC].")
    is_synthetic: Mapped[bool] = mapped_column(
        Boolean,
        default=False,
        server_default=false(),
        comment="A simulated participant (interject bots), entered through a synthetic link; not a person.",
    )
    is_pilot: Mapped[bool] = mapped_column(
        Boolean,
        default=False,
        server_default=false(),
        comment=(
            "A pilot participant (entered through a pilot link): left out of counterbalancing, and of the "
            "analysis unless asked for."
        ),
    )

    screening_round_trip_ms: Mapped[float | None] = mapped_column(
        Float, comment="Median round trip the connection check measured against the server [ms] (empty: no check)."
    )
    screening_throughput_mbit_s: Mapped[float | None] = mapped_column(
        Float, comment="Download throughput the connection check measured from the server [Mbit/s]."
    )
    screening_viewport_width_px: Mapped[int | None] = mapped_column(
        Integer, comment="Browser viewport width at the check [CSS px]."
    )
    screening_viewport_height_px: Mapped[int | None] = mapped_column(
        Integer, comment="Browser viewport height at the check [CSS px]."
    )
    screening_touch_only: Mapped[bool | None] = mapped_column(
        Boolean, comment="The device had a touch screen and no fine pointer (mouse, trackpad) at the check."
    )
    screening_failed: Mapped[str | None] = mapped_column(
        String(100),
        comment=(
            "What the check failed, comma-separated (round_trip, throughput, viewport, touch_only); empty when it"
            " passed or did not run."
        ),
    )
    screened_at: Mapped[datetime | None] = mapped_column(UTCDateTime, comment="When the check was reported [UTC].")

    study: Mapped[Study] = relationship(back_populates="participants")
    assignments: Mapped[list[ConditionAssignment]] = relationship(
        back_populates="participant", order_by="ConditionAssignment.block_index"
    )


class EntryLink(Base):
    __tablename__ = "entry_links"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, comment="Row id of the one-time link.")
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id"), index=True, comment="Study the link enters.")
    code_sha256: Mapped[str] = mapped_column(String(64), unique=True, comment="sha256 of the link code.")
    note: Mapped[str | None] = mapped_column(String(200), comment="Researcher's note (e.g. whom it was sent to).")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, comment="When generated [UTC].")
    participant_id: Mapped[int | None] = mapped_column(
        ForeignKey("participants.id"), unique=True, comment="Participant who used it (empty while unused)."
    )
    used_at: Mapped[datetime | None] = mapped_column(UTCDateTime, comment="First use [UTC].")
    is_synthetic: Mapped[bool] = mapped_column(
        Boolean,
        default=False,
        server_default=false(),
        comment="The link admits a simulated participant (interject bots), who is marked synthetic.",
    )
    is_pilot: Mapped[bool] = mapped_column(
        Boolean,
        default=False,
        server_default=false(),
        comment="The link admits a pilot participant (the researcher trying the study), who is marked pilot.",
    )


class ConditionAssignment(Base):
    __tablename__ = "condition_assignments"
    __table_args__ = (UniqueConstraint("participant_id", "block_index"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, comment="Row id.")
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), comment="Participant.")
    block_index: Mapped[int] = mapped_column(Integer, comment="Position of the block in their order (0-based).")
    block_label: Mapped[str] = mapped_column(String(60), comment="What the participant saw, e.g. 'Car B'.")
    condition_id: Mapped[str] = mapped_column(String(40), comment="Protocol condition id (never shown to them).")
    method: Mapped[str] = mapped_column(String(20), comment="evoi, uncertainty or random.")
    parameters: Mapped[dict[str, Any]] = mapped_column(JSON, comment="Method parameter by name, e.g. {'c': 0.05}.")
    beta: Mapped[float] = mapped_column(Float, comment="Precision of the robot's Boltzmann model (Eq. 1).")
    repeat_rule: Mapped[str] = mapped_column(String(20), comment="Repeat rule: exclude or reuse.")

    participant: Mapped[Participant] = relationship(back_populates="assignments")


class SurveyAnswer(Base):
    __tablename__ = "survey_answers"
    __table_args__ = (UniqueConstraint("participant_id", "page_id", "item_id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, comment="Row id.")
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), comment="Participant.")
    page_id: Mapped[str] = mapped_column(String(40), comment="Plan page, e.g. 'pre-survey', 'block-2-survey'.")
    survey: Mapped[SurveyKind] = mapped_column(_enum(SurveyKind, "survey_kind"), comment="pre, block or final.")
    block_index: Mapped[int | None] = mapped_column(Integer, comment="Block rated (0-based; empty for pre/final).")
    item_id: Mapped[str] = mapped_column(String(40), comment="Protocol item id (or 'attention_check').")
    item_kind: Mapped[str] = mapped_column(String(10), comment="likert, choice, number or text.")
    value_number: Mapped[float | None] = mapped_column(Float, comment="Likert point (1..points) or number answer.")
    value_text: Mapped[str | None] = mapped_column(Text, comment="Choice value or free text.")
    page_time_ms: Mapped[float | None] = mapped_column(Float, comment="Time the page was open, client clock [ms].")
    answered_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, comment="When stored [UTC].")


class Episode(Base):
    __tablename__ = "episodes"
    __table_args__ = (UniqueConstraint("participant_id", "page_id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, comment="Row id.")
    public_id: Mapped[str] = mapped_column(String(32), unique=True, comment="Opaque id the browser connects with.")
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True, comment="Participant.")
    page_id: Mapped[str] = mapped_column(String(40), comment="Plan page, e.g. 'block-1-episode-3' or 'practice'.")
    is_practice: Mapped[bool] = mapped_column(Boolean, comment="Practice drive (not part of any block).")
    block_index: Mapped[int | None] = mapped_column(Integer, comment="Block (0-based; empty for practice).")
    episode_index: Mapped[int] = mapped_column(Integer, comment="Position within the block (0-based).")
    scenario_index: Mapped[int] = mapped_column(
        Integer,
        server_default="0",
        comment=(
            "Which of the block's scenarios it drives: the index of its seed in the block's seed list (0-based;"
            " 0 for practice); equal to episode_index in a fixed order and in every episode from before revision 0007."
        ),
    )
    condition_id: Mapped[str] = mapped_column(String(40), comment="Protocol condition id.")
    method: Mapped[str] = mapped_column(String(20), comment="evoi, uncertainty or random.")
    parameters: Mapped[dict[str, Any]] = mapped_column(JSON, comment="Method parameter by name.")
    beta: Mapped[float] = mapped_column(Float, comment="Precision of the robot's Boltzmann model (Eq. 1).")
    repeat_rule: Mapped[str] = mapped_column(String(20), comment="Repeat rule: exclude or reuse.")
    seed: Mapped[int] = mapped_column(Integer, comment="Scenario seed (replay from seed + executed actions).")
    duration_s: Mapped[float] = mapped_column(Float, comment="Planned length [s] (simulated).")
    status: Mapped[EpisodeStatus] = mapped_column(
        _enum(EpisodeStatus, "episode_status"), comment="pending, running, completed or abandoned."
    )
    attempts: Mapped[int] = mapped_column(Integer, default=0, comment="Times a worker started or resumed it.")
    lease_owner: Mapped[str | None] = mapped_column(String(64), comment="Worker holding the episode (empty: none).")
    lease_expires_at: Mapped[datetime | None] = mapped_column(UTCDateTime, comment="End of the worker's lease [UTC].")
    hypotheses_seed: Mapped[int | None] = mapped_column(
        Integer, comment="Seed of the robot's task hypotheses drawn from the prior (set at first start)."
    )
    hypotheses_count: Mapped[int | None] = mapped_column(Integer, comment="Number of task hypotheses N.")
    model_sha256: Mapped[str | None] = mapped_column(String(64), comment="sha256 of the Q-network weights used.")
    task_prior: Mapped[str | None] = mapped_column(
        String(16), comment="Task prior the Q-network was trained on (its manifest's); empty before revision 0006."
    )
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime, comment="First start [UTC].")
    completed_at: Mapped[datetime | None] = mapped_column(UTCDateTime, comment="End [UTC].")


class EpisodeLeaseEvent(Base):
    """Append-only history of episode leases: who held which episode when (server instances, not participants).

    Every claim, renewal and release is a new row stamped with the database's clock, so the tenures of
    different owners can be checked afterwards never to overlap (tests/deploy/test_scale.py does).
    """

    __tablename__ = "episode_lease_events"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, comment="Row id (increases with time).")
    episode_id: Mapped[int] = mapped_column(ForeignKey("episodes.id"), index=True, comment="Episode.")
    owner: Mapped[str] = mapped_column(String(64), comment="Server process (host:pid:random) holding the lease.")
    attempt: Mapped[int] = mapped_column(Integer, comment="The episode's attempt number during this tenure.")
    kind: Mapped[LeaseEventKind] = mapped_column(
        _enum(LeaseEventKind, "lease_event_kind"), comment="claim, renew or release."
    )
    at: Mapped[datetime] = mapped_column(UTCDateTime, comment="When it happened, by the database's clock [UTC].")
    expires_at: Mapped[datetime | None] = mapped_column(
        UTCDateTime, comment="End of the lease after a claim or renewal [UTC]; empty for a release."
    )


class EgoFrame(Base):
    __tablename__ = "ego_frames"

    episode_id: Mapped[int] = mapped_column(ForeignKey("episodes.id"), primary_key=True, comment="Episode.")
    frame_index: Mapped[int] = mapped_column(Integer, primary_key=True, comment="Simulation frame (15 Hz), from 0.")
    t_s: Mapped[float] = mapped_column(Float, comment="Simulated time since the episode began [s].")
    x_m: Mapped[float] = mapped_column(Float, comment="Ego longitudinal position [m].")
    y_m: Mapped[float] = mapped_column(Float, comment="Ego lateral position [m].")
    vx_m_s: Mapped[float] = mapped_column(Float, comment="Ego longitudinal velocity [m/s].")
    vy_m_s: Mapped[float] = mapped_column(Float, comment="Ego lateral velocity [m/s].")
    heading_rad: Mapped[float] = mapped_column(Float, comment="Ego heading [rad].")
    speed_m_s: Mapped[float] = mapped_column(Float, comment="Ego speed [m/s].")
    lane_index: Mapped[int] = mapped_column(Integer, comment="Lane of the ego car, 0 = leftmost.")
    action: Mapped[int | None] = mapped_column(Integer, comment="Meta-action in effect (0..4), empty before the first.")
    crashed: Mapped[bool] = mapped_column(Boolean, comment="The ego car has collided.")
    on_road: Mapped[bool] = mapped_column(Boolean, comment="The ego car is on the road.")


class StepFeatures(Base):
    """What the driving reward reads at the end of each executed policy step, before any task.

    One row per executed 1 Hz step (``backend.envs.highway.RewardFeatures``), so an episode can be scored
    afterwards under any task, e.g. the participant's stated preferences: ``task_reward`` of a row is exactly
    the reward the env would have paid under that task.
    """

    __tablename__ = "step_features"

    episode_id: Mapped[int] = mapped_column(ForeignKey("episodes.id"), primary_key=True, comment="Episode.")
    step_index: Mapped[int] = mapped_column(
        Integer, primary_key=True, comment="Executed policy step (1 Hz), from 0; its ego frames are 15 k .. 15 k + 14."
    )
    collision: Mapped[float] = mapped_column(Float, comment="1 if the ego car has collided, else 0.")
    lane: Mapped[int] = mapped_column(Integer, comment="Target lane of the ego car, 0 = leftmost.")
    forward_speed_m_s: Mapped[float] = mapped_column(Float, comment="Ego speed times cos(heading) [m/s].")
    gap_m: Mapped[float | None] = mapped_column(
        Float, comment="Distance to the car ahead in the ego lane [m]; empty: no car ahead (an infinite gap)."
    )
    lane_change: Mapped[float] = mapped_column(Float, comment="1 if the step began a lane change, else 0.")
    acceleration_change: Mapped[float] = mapped_column(
        Float, comment="1 if the step changed the longitudinal command to faster or slower, else 0."
    )
    on_road: Mapped[float] = mapped_column(
        Float, comment="1 if the ego car is on the road, else 0 (multiplies the reward)."
    )


class Decision(Base):
    __tablename__ = "decisions"
    __table_args__ = (UniqueConstraint("episode_id", "step_index", "sub_index"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, comment="Row id.")
    episode_id: Mapped[int] = mapped_column(ForeignKey("episodes.id"), index=True, comment="Episode.")
    step_index: Mapped[int] = mapped_column(Integer, comment="Decision point (1 Hz policy step), from 0.")
    sub_index: Mapped[int] = mapped_column(Integer, comment="0 for the first decision at the state, +1 per answer.")
    t_s: Mapped[float] = mapped_column(Float, comment="Simulated time of the decision [s].")
    kind: Mapped[DecisionKind] = mapped_column(_enum(DecisionKind, "decision_kind"), comment="act or query.")
    action: Mapped[int | None] = mapped_column(Integer, comment="Action taken (act decisions).")
    query_a: Mapped[int | None] = mapped_column(Integer, comment="First action of the asked pair (query decisions).")
    query_b: Mapped[int | None] = mapped_column(Integer, comment="Second action of the asked pair.")
    value: Mapped[float] = mapped_column(Float, comment="The score the rule compared with its threshold.")
    scores: Mapped[Any] = mapped_column(JSON, comment="Every candidate's score (EVOI matrix, variances, ...).")
    belief_before: Mapped[list[float]] = mapped_column(JSON, comment="Posterior over the hypotheses, sums to 1.")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, comment="When stored [UTC].")


class Query(Base):
    __tablename__ = "queries"
    __table_args__ = (UniqueConstraint("episode_id", "idempotency_key"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, comment="Row id.")
    episode_id: Mapped[int] = mapped_column(ForeignKey("episodes.id"), index=True, comment="Episode.")
    decision_id: Mapped[int] = mapped_column(ForeignKey("decisions.id"), unique=True, comment="Decision that asked.")
    action_a: Mapped[int] = mapped_column(Integer, comment="First action of the pair, as decided.")
    action_b: Mapped[int] = mapped_column(Integer, comment="Second action of the pair.")
    left_action: Mapped[int] = mapped_column(Integer, comment="Action shown on the left of the screen.")
    right_action: Mapped[int] = mapped_column(Integer, comment="Action shown on the right of the screen.")
    status: Mapped[QueryStatus] = mapped_column(
        _enum(QueryStatus, "query_status"), comment="open, answered or timed_out."
    )
    chosen_action: Mapped[int | None] = mapped_column(Integer, comment="Action the person preferred.")
    chosen_side: Mapped[ScreenSide | None] = mapped_column(
        _enum(ScreenSide, "screen_side"), comment="Side of the screen they picked."
    )
    response_time_ms: Mapped[float | None] = mapped_column(
        Float,
        comment="From options shown to answer [ms]: the browser's measure when it lies within the server's "
        "(shown_at to answered_at), else the server's.",
    )
    shown_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, comment="When the options were sent [UTC].")
    answered_at: Mapped[datetime | None] = mapped_column(UTCDateTime, comment="When the answer was stored [UTC].")
    belief_before: Mapped[list[float]] = mapped_column(JSON, comment="Posterior before the answer.")
    belief_after: Mapped[list[float] | None] = mapped_column(JSON, comment="Posterior after the answer.")
    idempotency_key: Mapped[str | None] = mapped_column(
        String(64), comment="Client key of the answer; a resent answer is stored once."
    )


class ClientEvent(Base):
    __tablename__ = "client_events"
    __table_args__ = (UniqueConstraint("participant_id", "client_event_id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, comment="Row id.")
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True, comment="Participant.")
    episode_id: Mapped[int | None] = mapped_column(ForeignKey("episodes.id"), comment="Episode, if during one.")
    client_event_id: Mapped[str] = mapped_column(String(64), comment="Client's id of the event (stored once).")
    kind: Mapped[str] = mapped_column(String(20), comment="focus, blur, hidden, visible, reconnect, resize, ...")
    page_id: Mapped[str | None] = mapped_column(String(40), comment="Page open at the time.")
    client_time_ms: Mapped[float | None] = mapped_column(Float, comment="Client clock, Unix epoch [ms].")
    detail: Mapped[dict[str, Any] | None] = mapped_column(JSON, comment="Small event-specific data.")
    received_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, comment="When stored [UTC].")
